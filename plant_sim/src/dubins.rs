//! SafeRL's 2-D Dubins aircraft rejoin task (act3-ace/SafeRL,
//! `configs/rejoin/rejoin_continuous_default.yaml`), natively, without MuJoCo.
//!
//! Two coplanar Dubins platforms (x, y, heading θ, speed v ∈ [10, 100]): the lead flies
//! straight at constant speed, the wingman is the agent with a rudder (heading rate, ±6°/s)
//! and a throttle (acceleration, ±10 /s²). The goal is the rejoin region, a circle of
//! radius 150 whose centre sits 500 from the lead at aspect angle 60° (polar angle
//! 180° + 60° in the lead's frame) and turns with the lead.
//!
//! Facts kept from SafeRL, with the file each comes from:
//! - dynamics (`aerospace/models/dubins/platforms.py`): ẋ = v cos θ, ẏ = v sin θ, θ̇ =
//!   rudder, v̇ = throttle, the throttle cut to zero at a speed bound. SafeRL hands this
//!   to an ODE solver; the controls are constant over a hold, so we integrate it in closed
//!   form (speed piecewise linear, position the exact integral), for any held duration.
//! - actions (`rescale: true` continuous actuators): the policy's action is in [−1, 1]²
//!   and scales to the actuators' bounds.
//! - observation (`aerospace/tasks/rejoin/processors.py`, `DubinsObservationProcessor`,
//!   reference = wingman): wingman→lead and wingman→rejoin-centre vectors, the wingman's
//!   and the lead's velocities, all rotated into the wingman's frame; the paper's 8-dim
//!   `rect` mode (positions / 10000, velocities / 100, clipped to [−1, 1]). SafeRL's
//!   `magnorm` mode is 12-dim in 2-D (magnitude plus unit vector per quantity); the paper
//!   (Table IV: state dimension 8; Appendix B: "rect norm") used `rect`.
//! - rewards (same file and `environment/tasks/processor/reward.py`): 0.1 per second in
//!   the region (refunded in full on leaving it), 0.25 the first time in, the exponential
//!   distance change 2(e^{−a·d} − e^{−a·d_prev}) to the region centre with a = ln 2 / 1000,
//!   −1 on failure, +1 on success.
//! - statuses and the episode's end (`DubinsFailureStatus`, `DubinsSuccessStatus`,
//!   `environment/tasks/env.py`): failure on separation < 100 (crash), ≥ 40000
//!   (distance) or the timeout, success after more than 20 s continuously in the region;
//!   the episode ends on either.
//! - initial conditions (`RandBoundsInitializer`, `WingmanPolarInitializer`): the lead
//!   uniform in [−4000, 4000]², heading in [0, 2π), speed in [40, 60]; the wingman at a
//!   radius in [1000, 10000] and an angle in [0, 2π) around it, heading in [0, 2π), speed
//!   in [10, 100].
//!
//! One deliberate difference: SafeRL times out when its elapsed time exceeds 1000 s
//! (step 1001); here the timeout is step 1000, so that an episode is at most 1000 steps
//! as in the MuJoCo benchmarks, whatever the jitter does to elapsed time. Every status
//! that accumulates time (time in the region, the per-second reward) uses the held
//! duration of the step, so the timing threat changes them as it would change time.

use std::f64::consts::{LN_2, PI};

use schedules::rng::{Rng, Stream};
use schedules::timing::{ControlPeriod, Integration};

use crate::plant::{InitialState, Plant, Snapshot, StepOutcome};
use crate::{EnvId, PlantError};

/// SafeRL's `step_size`: one control step is one simulated second.
pub const STEP_SECONDS: f64 = 1.0;
pub const SPEED_MIN: f64 = 10.0;
pub const SPEED_MAX: f64 = 100.0;
/// The rudder's bound (heading rate, rad/s): 6°/s.
pub const RUDDER_MAX: f64 = 6.0 * PI / 180.0;
/// The throttle's bound (acceleration, per s²).
pub const THROTTLE_MAX: f64 = 10.0;
/// Separation below which the aircraft have collided (SafeRL's `safety_margin.aircraft`).
pub const COLLISION_DISTANCE: f64 = 100.0;
/// Separation at or beyond which the wingman has been lost (`max_goal_distance`).
pub const MAX_DISTANCE: f64 = 40_000.0;
pub const TIMEOUT_STEPS: u64 = 1000;
pub const REJOIN_RADIUS: f64 = 150.0;
pub const REJOIN_OFFSET: f64 = 500.0;
/// The region's aspect angle behind the lead, degrees.
pub const REJOIN_ASPECT_DEG: f64 = 60.0;
/// Continuous seconds in the region that count as a rejoin (`success_time`).
pub const SUCCESS_SECONDS: f64 = 20.0;
const REWARD_IN_REJOIN_PER_SECOND: f64 = 0.1;
const REWARD_FIRST_REJOIN: f64 = 0.25;
const DISTANCE_REWARD_SCALE: f64 = 2.0;
const DISTANCE_REWARD_PIVOT: f64 = 1000.0;
const POSITION_SCALE: f64 = 10_000.0;
const VELOCITY_SCALE: f64 = 100.0;
/// Below this |ω·T| the closed-form turn divides by a vanishing ω; a second-order
/// expansion is exact to far below the double's resolution there.
const STRAIGHT_TURN: f64 = 1e-6;

/// Why an episode failed, as SafeRL names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    Crash,
    Timeout,
    Distance,
}

impl Failure {
    pub fn name(self) -> &'static str {
        match self {
            Failure::Crash => "crash",
            Failure::Timeout => "timeout",
            Failure::Distance => "distance",
        }
    }
}

/// One Dubins platform's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Aircraft {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed: f64,
}

impl Aircraft {
    /// Holds (heading rate `omega`, acceleration `accel`) for `duration` seconds, exactly:
    /// the speed ramps until it meets a bound (where SafeRL cuts the throttle), then stays.
    fn advance(&mut self, omega: f64, accel: f64, duration: f64) {
        let to_bound = if accel > 0.0 {
            ((SPEED_MAX - self.speed) / accel).max(0.0)
        } else if accel < 0.0 {
            ((SPEED_MIN - self.speed) / accel).max(0.0)
        } else {
            f64::INFINITY
        };
        let ramp = duration.min(to_bound);
        self.segment(omega, accel, ramp);
        if ramp < duration {
            self.speed = if accel > 0.0 { SPEED_MAX } else { SPEED_MIN };
            self.segment(omega, 0.0, duration - ramp);
        }
    }

    /// ∫₀ᵀ (v₀ + a·t)(cos θ(t), sin θ(t)) dt with θ(t) = θ₀ + ω·t.
    fn segment(&mut self, omega: f64, accel: f64, t: f64) {
        if t <= 0.0 {
            return;
        }
        let (v0, th0) = (self.speed, self.heading);
        let th1 = th0 + omega * t;
        let (s0, c0) = th0.sin_cos();
        let (dx, dy) = if (omega * t).abs() < STRAIGHT_TURN {
            let lin = v0 * t + 0.5 * accel * t * t;
            let quad = omega * (0.5 * v0 * t * t + accel * t * t * t / 3.0);
            (c0 * lin - s0 * quad, s0 * lin + c0 * quad)
        } else {
            let (s1, c1) = th1.sin_cos();
            let v1 = v0 + accel * t;
            let w2 = omega * omega;
            ((v1 * s1 - v0 * s0) / omega + accel * (c1 - c0) / w2, (v0 * c0 - v1 * c1) / omega + accel * (s1 - s0) / w2)
        };
        self.x += dx;
        self.y += dy;
        self.heading = th1;
        self.speed = (v0 + accel * t).clamp(SPEED_MIN, SPEED_MAX);
    }

    fn velocity(&self) -> (f64, f64) {
        let (s, c) = self.heading.sin_cos();
        (self.speed * c, self.speed * s)
    }
}

/// The task's bookkeeping beside the two aircraft (SafeRL's status and reward processors'
/// state machines).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Episode {
    steps: u64,
    time: f64,
    in_rejoin: bool,
    /// The rejoin reward paid since the region was last entered (refunded on leaving).
    rejoin_paid: f64,
    first_rejoin_paid: bool,
    rejoin_time: f64,
    /// Distance to the region's centre after the previous step.
    region_distance: f64,
    failure: Option<Failure>,
    success: bool,
}

/// The lead's, the wingman's and the task's state, in the order a snapshot stores them.
const SNAPSHOT_LEN: usize = 8 + 9;

/// The DubinsRejoin plant.
#[derive(Debug, Clone)]
pub struct DubinsRejoin {
    lead: Aircraft,
    wingman: Aircraft,
    episode: Episode,
    period: ControlPeriod,
    /// World, lead, wingman, rejoin centre: positions (3 each) and quaternions (w, x, y, z).
    positions: [f64; 12],
    quaternions: [f64; 16],
}

const LOW: [f64; 2] = [-1.0, -1.0];
const HIGH: [f64; 2] = [1.0, 1.0];

impl DubinsRejoin {
    pub fn new() -> DubinsRejoin {
        let period = ControlPeriod::new(STEP_SECONDS, 1).expect("1 s, one substep is a valid period");
        let mut plant = DubinsRejoin {
            lead: Aircraft::default(),
            wingman: Aircraft::default(),
            episode: Episode::default(),
            period,
            positions: [0.0; 12],
            quaternions: [0.0; 16],
        };
        plant.reset_from_seed(0);
        plant
    }

    pub fn lead(&self) -> Aircraft {
        self.lead
    }

    pub fn wingman(&self) -> Aircraft {
        self.wingman
    }

    /// Lead–wingman distance.
    pub fn separation(&self) -> f64 {
        (self.lead.x - self.wingman.x).hypot(self.lead.y - self.wingman.y)
    }

    /// Centre of the rejoin region.
    pub fn rejoin_center(&self) -> (f64, f64) {
        let theta = PI + REJOIN_ASPECT_DEG.to_radians();
        let (ox, oy) = (REJOIN_OFFSET * theta.cos(), REJOIN_OFFSET * theta.sin());
        let (s, c) = self.lead.heading.sin_cos();
        (self.lead.x + c * ox - s * oy, self.lead.y + s * ox + c * oy)
    }

    pub fn in_rejoin(&self) -> bool {
        self.region_distance() <= REJOIN_RADIUS
    }

    pub fn failure(&self) -> Option<Failure> {
        self.episode.failure
    }

    /// More than 20 s continuously in the region.
    pub fn success(&self) -> bool {
        self.episode.success
    }

    fn region_distance(&self) -> f64 {
        let (cx, cy) = self.rejoin_center();
        (cx - self.wingman.x).hypot(cy - self.wingman.y)
    }

    fn start_episode(&mut self) {
        self.episode =
            Episode { region_distance: self.region_distance(), in_rejoin: self.in_rejoin(), ..Episode::default() };
        self.update_poses();
    }

    /// Body frames for visualisation: world, lead, wingman, rejoin centre.
    pub fn body_poses(&self) -> (&[f64], &[f64]) {
        (&self.positions, &self.quaternions)
    }

    pub fn body_names(&self) -> Vec<String> {
        ["world", "lead", "wingman", "rejoin_region"].map(String::from).to_vec()
    }

    /// Both aircraft as arrows along their headings, the rejoin region, and the collision
    /// radius around the lead (frames as in [`Self::body_names`]).
    pub fn visuals(&self) -> Vec<crate::scene::Visual> {
        use crate::scene::{Shape, Visual};
        let part = |name: &str, body, shape, rgba| Visual {
            name: name.into(),
            body,
            shape,
            pos: [0.0; 3],
            quat: [1.0, 0.0, 0.0, 0.0],
            rgba,
        };
        vec![
            part("lead", 1, Shape::Arrow { length: 400.0, width: 120.0 }, [0.13, 0.13, 0.13, 1.0]),
            part("wingman", 2, Shape::Arrow { length: 400.0, width: 120.0 }, [0.28, 0.47, 0.66, 1.0]),
            part("rejoin_region", 3, Shape::Circle { radius: REJOIN_RADIUS }, [0.35, 0.6, 0.31, 1.0]),
            part("collision_radius", 1, Shape::Circle { radius: COLLISION_DISTANCE }, [0.75, 0.19, 0.19, 1.0]),
        ]
    }

    fn update_poses(&mut self) {
        let (cx, cy) = self.rejoin_center();
        let frames = [
            (0.0, 0.0, 0.0),
            (self.lead.x, self.lead.y, self.lead.heading),
            (self.wingman.x, self.wingman.y, self.wingman.heading),
            (cx, cy, self.lead.heading),
        ];
        for (b, (x, y, heading)) in frames.into_iter().enumerate() {
            self.positions[3 * b..3 * b + 3].copy_from_slice(&[x, y, 0.0]);
            let (s, c) = (heading / 2.0).sin_cos();
            self.quaternions[4 * b..4 * b + 4].copy_from_slice(&[c, 0.0, 0.0, s]);
        }
    }
}

impl Default for DubinsRejoin {
    fn default() -> Self {
        DubinsRejoin::new()
    }
}

/// Rotates world vector (x, y) into the frame of an aircraft with `heading`.
fn into_frame(heading: f64, x: f64, y: f64) -> (f64, f64) {
    let (s, c) = heading.sin_cos();
    (c * x + s * y, -s * x + c * y)
}

impl Plant for DubinsRejoin {
    fn env_name(&self) -> &'static str {
        EnvId::DubinsRejoin.name()
    }
    fn obs_dim(&self) -> usize {
        8
    }
    fn act_dim(&self) -> usize {
        2
    }
    fn action_low(&self) -> &[f64] {
        &LOW
    }
    fn action_high(&self) -> &[f64] {
        &HIGH
    }
    fn actuator_name(&self, index: usize) -> String {
        match index {
            0 => "rudder".into(),
            1 => "throttle".into(),
            _ => format!("#{index}"),
        }
    }
    fn period(&self) -> ControlPeriod {
        self.period
    }
    fn set_timestep(&mut self, _timestep: f64) -> Result<(), PlantError> {
        // The dynamics are integrated in closed form over each 1 s step.
        Err(PlantError::Unsupported { env: "DubinsRejoin", what: "a replaced integrator step (the paper protocol)" })
    }
    fn time(&self) -> f64 {
        self.episode.time
    }

    fn reset_from_seed(&mut self, seed: u64) {
        let mut rng = Rng::new(seed, Stream::ResetNoise);
        let tau = 2.0 * PI;
        self.lead = Aircraft {
            heading: rng.uniform_in(0.0, tau),
            speed: rng.uniform_in(40.0, 60.0),
            x: rng.uniform_in(-4000.0, 4000.0),
            y: rng.uniform_in(-4000.0, 4000.0),
        };
        let radius = rng.uniform_in(1000.0, 10_000.0);
        let angle = rng.uniform_in(0.0, tau);
        self.wingman = Aircraft {
            x: self.lead.x + radius * angle.cos(),
            y: self.lead.y + radius * angle.sin(),
            heading: rng.uniform_in(0.0, tau),
            speed: rng.uniform_in(SPEED_MIN, SPEED_MAX),
        };
        self.start_episode();
    }

    /// `qpos` = lead (x, y, heading), wingman (x, y, heading); `qvel` = lead and wingman
    /// speeds (within [10, 100]).
    fn reset_to(&mut self, init: &InitialState) -> Result<(), PlantError> {
        init.check(self.env_name(), 6, 2)?;
        if let Some((index, &value)) = init.qvel.iter().enumerate().find(|(_, v)| !(SPEED_MIN..=SPEED_MAX).contains(*v))
        {
            return Err(PlantError::OutOfBounds {
                field: "qvel".into(),
                index,
                value,
                low: SPEED_MIN,
                high: SPEED_MAX,
                what: "aircraft speed",
            });
        }
        let (p, v) = (&init.qpos, &init.qvel);
        self.lead = Aircraft { x: p[0], y: p[1], heading: p[2], speed: v[0] };
        self.wingman = Aircraft { x: p[3], y: p[4], heading: p[5], speed: v[1] };
        self.start_episode();
        Ok(())
    }

    fn joint_state(&self) -> InitialState {
        let (l, w) = (self.lead, self.wingman);
        InitialState { qpos: vec![l.x, l.y, l.heading, w.x, w.y, w.heading], qvel: vec![l.speed, w.speed] }
    }

    fn observe(&self, out: &mut [f64]) {
        let w = self.wingman;
        let (cx, cy) = self.rejoin_center();
        let (lvx, lvy) = self.lead.velocity();
        let (wvx, wvy) = w.velocity();
        let vectors = [
            (into_frame(w.heading, self.lead.x - w.x, self.lead.y - w.y), POSITION_SCALE),
            (into_frame(w.heading, cx - w.x, cy - w.y), POSITION_SCALE),
            (into_frame(w.heading, wvx, wvy), VELOCITY_SCALE),
            (into_frame(w.heading, lvx, lvy), VELOCITY_SCALE),
        ];
        for (k, ((a, b), scale)) in vectors.into_iter().enumerate() {
            out[2 * k] = (a / scale).clamp(-1.0, 1.0);
            out[2 * k + 1] = (b / scale).clamp(-1.0, 1.0);
        }
    }

    /// `mode` does not matter: the closed form is exact for every held duration.
    fn step(&mut self, action: &[f64], held: f64, _mode: Integration) -> StepOutcome {
        debug_assert_eq!(action.len(), 2);
        self.lead.advance(0.0, 0.0, held);
        self.wingman.advance(action[0] * RUDDER_MAX, action[1] * THROTTLE_MAX, held);

        let was_in = self.episode.in_rejoin;
        let after = self.region_distance();
        let now_in = after <= REJOIN_RADIUS;
        let separation = self.separation();
        let ep = &mut self.episode;
        ep.steps += 1;
        ep.time += held;
        ep.in_rejoin = now_in;
        ep.rejoin_time = if now_in { ep.rejoin_time + held } else { 0.0 };
        ep.failure = if separation < COLLISION_DISTANCE {
            Some(Failure::Crash)
        } else if ep.steps >= TIMEOUT_STEPS {
            Some(Failure::Timeout)
        } else if separation >= MAX_DISTANCE {
            Some(Failure::Distance)
        } else {
            None
        };
        ep.success = ep.rejoin_time > SUCCESS_SECONDS;

        let mut reward = 0.0;
        if now_in && was_in {
            let paid = REWARD_IN_REJOIN_PER_SECOND * held;
            ep.rejoin_paid += paid;
            reward += paid;
        } else if !now_in && was_in {
            reward -= ep.rejoin_paid;
            ep.rejoin_paid = 0.0;
        }
        if now_in && !ep.first_rejoin_paid {
            ep.first_rejoin_paid = true;
            reward += REWARD_FIRST_REJOIN;
        }
        let before = ep.region_distance;
        ep.region_distance = after;
        let a = LN_2 / DISTANCE_REWARD_PIVOT;
        reward += DISTANCE_REWARD_SCALE * ((-a * after).exp() - (-a * before).exp());
        if ep.failure.is_some() {
            reward -= 1.0;
        }
        if ep.success {
            reward += 1.0;
        }
        let terminated = ep.failure.is_some() || ep.success;
        self.update_poses();
        StepOutcome { reward, terminated }
    }

    fn new_snapshot(&self) -> Snapshot {
        Snapshot { values: vec![0.0; SNAPSHOT_LEN] }
    }

    fn save(&self, into: &mut Snapshot) {
        let (l, w, e) = (self.lead, self.wingman, self.episode);
        let failure = match e.failure {
            None => 0.0,
            Some(Failure::Crash) => 1.0,
            Some(Failure::Timeout) => 2.0,
            Some(Failure::Distance) => 3.0,
        };
        into.values.copy_from_slice(&[
            l.x,
            l.y,
            l.heading,
            l.speed,
            w.x,
            w.y,
            w.heading,
            w.speed,
            e.steps as f64,
            e.time,
            f64::from(u8::from(e.in_rejoin)),
            e.rejoin_paid,
            f64::from(u8::from(e.first_rejoin_paid)),
            e.rejoin_time,
            e.region_distance,
            failure,
            f64::from(u8::from(e.success)),
        ]);
    }

    fn restore(&mut self, from: &Snapshot) {
        let v = &from.values;
        self.lead = Aircraft { x: v[0], y: v[1], heading: v[2], speed: v[3] };
        self.wingman = Aircraft { x: v[4], y: v[5], heading: v[6], speed: v[7] };
        self.episode = Episode {
            steps: v[8] as u64,
            time: v[9],
            in_rejoin: v[10] != 0.0,
            rejoin_paid: v[11],
            first_rejoin_paid: v[12] != 0.0,
            rejoin_time: v[13],
            region_distance: v[14],
            failure: match v[15] as u8 {
                1 => Some(Failure::Crash),
                2 => Some(Failure::Timeout),
                3 => Some(Failure::Distance),
                _ => None,
            },
            success: v[16] != 0.0,
        };
        self.update_poses();
    }

    fn divergences(&self) -> u64 {
        0
    }

    fn separation(&self) -> Option<f64> {
        Some(DubinsRejoin::separation(self))
    }

    fn outcome(&self) -> Option<&'static str> {
        match (self.episode.failure, self.episode.success) {
            (Some(f), _) => Some(f.name()),
            (None, true) => Some("success"),
            (None, false) => None,
        }
    }
}
