//! SafeRL's 2-D Dubins aircraft rejoin task as the paper ran it (act3-ace/SafeRL,
//! `configs/rejoin/rejoin_default.yaml`, observation mode `rect`), natively, without MuJoCo.
//!
//! Two coplanar Dubins platforms (x, y, heading θ, speed v ∈ [200, 400]): the lead flies
//! straight at constant speed, the wingman is the agent with a rudder (heading rate,
//! ±0.174533 rad/s) and a throttle (acceleration, ±96.5 /s²). The goal is the rejoin
//! region, a circle of radius 150 whose centre sits 500 from the lead at aspect angle 60°
//! (polar angle 180° + 60° in the lead's frame) and turns with the lead.
//!
//! Facts kept from SafeRL, with the file each comes from:
//! - dynamics (`aerospace/models/dubins/platforms.py`): ẋ = v cos θ, ẏ = v sin θ, θ̇ =
//!   rudder, v̇ = throttle, the throttle cut to zero at a speed bound and the speed clamped
//!   to its bounds after the step. The wingman integrates with `solve_ivp`'s RK45 at its
//!   default tolerances (`integration_method: RK45`), reproduced step for step in
//!   [`crate::rk45`]; the lead with SafeRL's default forward Euler (exact for its straight,
//!   unaccelerated flight). A step held for d seconds integrates over d, as SafeRL's
//!   `step_size` = d would.
//! - actions (`environment/models/platforms.py`, `rescale: true` continuous actuators):
//!   the policy's action is clipped to [−1, 1]² and mapped to the bounds as
//!   low + (a + 1)(high − low)/2.
//! - observation (`aerospace/tasks/rejoin/processors.py`, `DubinsObservationProcessor`,
//!   reference = wingman, mode `rect`): wingman→lead and wingman→rejoin-centre vectors, the
//!   wingman's and the lead's velocities, all rotated into the wingman's frame, positions
//!   / 1000 and velocities / 400, clipped to [−1, 1]. The paper (Table IV: state dimension
//!   8; Appendix B: "rect norm") used `rect`; the config's own `magnorm` is 12-dim.
//! - rewards (same file, `environment/tasks/processor/reward.py`,
//!   `aerospace/tasks/docking/processors.py`), summed in the config's order: 0.1 per
//!   second in the region (refunded in full on leaving it), 0.25 the first time in, the
//!   exponential distance change 2(e^{−a·d} − e^{−a·d_prev}) to the region centre with
//!   a = ln 2 / 5000, −1 on failure, and on success 1 + (1 − t/1000) with t the elapsed
//!   time.
//! - statuses and the episode's end (`DubinsFailureStatus`, `DubinsSuccessStatus`,
//!   `environment/tasks/env.py`): failure on separation < 100 (crash), elapsed time
//!   > 1000 s (timeout: step 1001 at 1 s per step) or separation ≥ 40000 (distance),
//!   checked in that order; success after more than 20 s continuously in the region; the
//!   episode ends on either. Every status that accumulates time uses the held duration.
//! - initial conditions (`RandBoundsInitializer`, `WingmanPolarInitializer`): the lead
//!   uniform in [5000, 10000]², heading in [0, 2π), speed in [250, 300]; the wingman at a
//!   radius in [5000, 10000] and an angle in [0, 2π) around it, heading in [0, 2π), speed
//!   in [200, 400].
//!
//! `tests/e2e/saferl_parity.rs` runs SafeRL's own code on the same states and actions.

use std::f64::consts::{LN_2, PI};

use schedules::rng::{Rng, Stream};
use schedules::timing::{ControlPeriod, Integration};

use crate::plant::{InitialState, Plant, Snapshot, StepOutcome};
use crate::{EnvId, PlantError};

/// SafeRL's `step_size`: one control step is one simulated second.
pub const STEP_SECONDS: f64 = 1.0;
/// Both platforms' `v_min` and `v_max`.
pub const SPEED_MIN: f64 = 200.0;
pub const SPEED_MAX: f64 = 400.0;
/// The rudder's bound (heading rate, rad/s), as the config writes it (10°/s).
pub const RUDDER_MAX: f64 = 0.174533;
/// The throttle's bound (acceleration, per s²).
pub const THROTTLE_MAX: f64 = 96.5;
/// Separation below which the aircraft have collided (SafeRL's `safety_margin.aircraft`).
pub const COLLISION_DISTANCE: f64 = 100.0;
/// Separation at or beyond which the wingman has been lost (`max_goal_distance`).
pub const MAX_DISTANCE: f64 = 40_000.0;
/// Elapsed seconds beyond which the episode times out (`timeout`, compared with `>`).
pub const TIMEOUT_SECONDS: f64 = 1000.0;
pub const REJOIN_RADIUS: f64 = 150.0;
pub const REJOIN_OFFSET: f64 = 500.0;
/// The region's aspect angle behind the lead, degrees.
pub const REJOIN_ASPECT_DEG: f64 = 60.0;
/// Continuous seconds in the region that count as a rejoin (`success_time`).
pub const SUCCESS_SECONDS: f64 = 20.0;
/// The lead's initial box (both coordinates), heading range and speeds; the wingman's
/// radius around it and speeds (the initializers of `rejoin_default.yaml`).
pub const LEAD_POSITION: (f64, f64) = (5000.0, 10_000.0);
pub const LEAD_SPEED: (f64, f64) = (250.0, 300.0);
pub const WINGMAN_RADIUS: (f64, f64) = (5000.0, 10_000.0);
pub const WINGMAN_SPEED: (f64, f64) = (SPEED_MIN, SPEED_MAX);
const REWARD_IN_REJOIN_PER_SECOND: f64 = 0.1;
const REWARD_FIRST_REJOIN: f64 = 0.25;
const DISTANCE_REWARD_SCALE: f64 = 2.0;
const DISTANCE_REWARD_PIVOT: f64 = 5000.0;
const SUCCESS_REWARD: f64 = 1.0;
/// The success reward's time bonus: 1 − t / this (`SuccessRewardProcessor.timeout`).
const SUCCESS_REWARD_TIMEOUT: f64 = 1000.0;
const FAILURE_REWARD: f64 = -1.0;
const POSITION_SCALE: f64 = 1000.0;
const VELOCITY_SCALE: f64 = 400.0;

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
    fn vector(&self) -> [f64; 4] {
        [self.x, self.y, self.heading, self.speed]
    }

    fn from_vector(v: [f64; 4]) -> Aircraft {
        Aircraft { x: v[0], y: v[1], heading: v[2], speed: v[3] }
    }

    /// `Dubins2dDynamics.step` with forward Euler (the lead's default): one derivative
    /// times the held duration, then the speed clamped.
    fn advance_euler(&mut self, rudder: f64, throttle: f64, duration: f64) {
        let y = self.vector();
        let dx = derivative(&y, rudder, throttle);
        *self = Aircraft::from_vector(std::array::from_fn(|i| y[i] + duration * dx[i]));
        self.speed = self.speed.clamp(SPEED_MIN, SPEED_MAX);
    }

    /// `Dubins2dDynamics.step` with `integration_method: RK45` (the wingman's). A step the
    /// solver gives up on (only non-finite controls do that) keeps the state it reached, as
    /// SafeRL keeps `sol.y[:, -1]`; the caller counts it as a divergence.
    fn advance_rk45(&mut self, rudder: f64, throttle: f64, duration: f64) -> bool {
        let (y, gave_up) = match crate::rk45::solve(|y| derivative(y, rudder, throttle), self.vector(), duration) {
            Ok((y, _)) => (y, false),
            Err(stop) => (stop.y, true),
        };
        *self = Aircraft::from_vector(y);
        self.speed = self.speed.clamp(SPEED_MIN, SPEED_MAX);
        gave_up
    }

    fn velocity(&self) -> (f64, f64) {
        let (s, c) = self.heading.sin_cos();
        (self.speed * c, self.speed * s)
    }
}

/// `Dubins2dDynamics.dx`: the throttle is cut at a speed bound it pushes against.
fn derivative(y: &[f64; 4], rudder: f64, throttle: f64) -> [f64; 4] {
    let (heading, v) = (y[2], y[3]);
    let throttle =
        if (v <= SPEED_MIN && throttle < 0.0) || (v >= SPEED_MAX && throttle > 0.0) { 0.0 } else { throttle };
    [v * heading.cos(), v * heading.sin(), rudder, throttle]
}

/// `ActionPreprocessorContinuousRescale` with `post_activation: clip`: [−1, 1] onto
/// [−bound, bound], in SafeRL's order of operations.
fn rescale(action: f64, bound: f64) -> f64 {
    let (low, high) = (-bound, bound);
    low + (action.clamp(-1.0, 1.0) + 1.0) * (high - low) / 2.0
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
    /// Steps whose wingman integration gave up (non-finite actions).
    divergences: u64,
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
            divergences: 0,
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
        // SafeRL integrates each held duration with its own solver: there is no substep.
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
            speed: rng.uniform_in(LEAD_SPEED.0, LEAD_SPEED.1),
            x: rng.uniform_in(LEAD_POSITION.0, LEAD_POSITION.1),
            y: rng.uniform_in(LEAD_POSITION.0, LEAD_POSITION.1),
        };
        let radius = rng.uniform_in(WINGMAN_RADIUS.0, WINGMAN_RADIUS.1);
        let angle = rng.uniform_in(0.0, tau);
        self.wingman = Aircraft {
            x: self.lead.x + radius * angle.cos(),
            y: self.lead.y + radius * angle.sin(),
            heading: rng.uniform_in(0.0, tau),
            speed: rng.uniform_in(WINGMAN_SPEED.0, WINGMAN_SPEED.1),
        };
        self.start_episode();
    }

    /// `qpos` = lead (x, y, heading), wingman (x, y, heading); `qvel` = lead and wingman
    /// speeds. Any finite positions and headings are accepted (a user may start anywhere);
    /// speeds must lie within the platforms' [200, 400], which SafeRL's dynamics assume.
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

    /// `mode` does not matter: SafeRL's integrators (RK45 for the wingman, Euler for the
    /// lead) run over the held duration whatever the MuJoCo plants would do.
    fn step(&mut self, action: &[f64], held: f64, _mode: Integration) -> StepOutcome {
        debug_assert_eq!(action.len(), 2);
        self.lead.advance_euler(0.0, 0.0, held);
        if self.wingman.advance_rk45(rescale(action[0], RUDDER_MAX), rescale(action[1], THROTTLE_MAX), held) {
            self.divergences += 1;
        }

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
        } else if ep.time > TIMEOUT_SECONDS {
            Some(Failure::Timeout)
        } else if separation >= MAX_DISTANCE {
            Some(Failure::Distance)
        } else {
            None
        };
        ep.success = ep.rejoin_time > SUCCESS_SECONDS;

        // The reward processors in the config's order, each adding its step value.
        let mut reward = 0.0;
        if now_in && was_in {
            let paid = REWARD_IN_REJOIN_PER_SECOND * held;
            ep.rejoin_paid += paid;
            reward += paid;
        } else if !now_in && was_in {
            reward += -ep.rejoin_paid;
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
            reward += FAILURE_REWARD;
        }
        if ep.success {
            reward += SUCCESS_REWARD + (1.0 - ep.time / SUCCESS_REWARD_TIMEOUT);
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
        self.divergences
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
