//! gymnasium 1.4's MuJoCo locomotion environments (v4), reimplemented on libmujoco.
//!
//! Each rule mirrors a line of gymnasium/envs/mujoco/*_v4.py; the parity tests compare
//! against those classes. One deliberate omission: gymnasium calls
//! `mj_rnePostConstraint` after every step to fill `cfrc_ext`, which only the
//! contact-force observations read; with `use_contact_forces=False` nothing does, and the
//! next `mj_step` recomputes it, so skipping it changes no observation or reward.

use schedules::rng::{Rng, Stream};
use schedules::timing::{ControlPeriod, Integration, plan_substeps};

use crate::mujoco::Sim;
use crate::plant::{InitialState, Plant, Snapshot, StepOutcome};
use crate::{EnvId, EnvSpec, PlantError, VelocityNoise, assets};
use mujoco_rs::mujoco_c::mjtObj;

/// A MuJoCo benchmark plant.
#[derive(Debug)]
pub struct GymPlant {
    spec: &'static EnvSpec,
    sim: Sim,
    period: ControlPeriod,
    low: Vec<f64>,
    high: Vec<f64>,
    /// Ant's torso body id (its reward tracks that frame's x).
    torso: usize,
    /// The x that the next step's forward reward is measured from. gymnasium reads it
    /// from `data` before stepping; keeping it here lets a restored snapshot reproduce it
    /// (Ant's `xpos` is derived data that `mj_setState` does not restore).
    progress_x: f64,
}

impl GymPlant {
    /// Loads the environment's pinned model and resets it with seed 0.
    pub fn new(env: EnvId) -> Result<Self, PlantError> {
        let spec = env.mujoco_spec().ok_or(PlantError::NotMujoco { env: env.name() })?;
        let path = assets::model_path(spec)?;
        let sim = Sim::load(&path).map_err(|msg| PlantError::ModelCompile { path: path.clone(), msg })?;
        let period = ControlPeriod::new(sim.timestep(), spec.frame_skip)?;
        let range = sim.ctrlrange();
        let low = range.chunks(2).map(|r| r[0]).collect();
        let high = range.chunks(2).map(|r| r[1]).collect();
        let torso = if env == EnvId::AntV4 {
            sim.name_to_id(mjtObj::mjOBJ_BODY, "torso")
                .ok_or_else(|| PlantError::ModelCompile { path, msg: "no body named 'torso'".into() })?
        } else {
            0
        };
        let mut plant = GymPlant { spec, sim, period, low, high, torso, progress_x: 0.0 };
        plant.reset_from_seed(0);
        Ok(plant)
    }

    pub fn spec(&self) -> &'static EnvSpec {
        self.spec
    }

    /// Positions (3 per body) and orientations (w, x, y, z quaternions, 4 per body) of
    /// every body frame, world first, for visualisation.
    pub fn body_poses(&self) -> (&[f64], &[f64]) {
        (self.sim.xpos(), self.sim.xquat())
    }

    /// Every geom of the model, to draw the robot (see [`crate::scene`]).
    pub fn visuals(&self) -> Vec<crate::scene::Visual> {
        self.sim.visuals()
    }

    pub fn body_names(&self) -> Vec<String> {
        self.sim.body_names()
    }

    /// The simulator itself, for benchmarks that compare against bare `mj_step`.
    pub(crate) fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    fn progress_coordinate(&self) -> f64 {
        match self.spec.id {
            EnvId::AntV4 => self.sim.xpos()[3 * self.torso],
            _ => self.sim.qpos()[0],
        }
    }

    fn is_healthy(&self) -> bool {
        let (qpos, qvel) = (self.sim.qpos(), self.sim.qvel());
        match self.spec.id {
            EnvId::HalfCheetahV4 | EnvId::DubinsRejoin => true,
            EnvId::HopperV4 => {
                let (z, angle) = (qpos[1], qpos[2]);
                let state_ok = qpos[2..].iter().chain(qvel).all(|&s| -100.0 < s && s < 100.0);
                state_ok && 0.7 < z && z < f64::INFINITY && -0.2 < angle && angle < 0.2
            }
            EnvId::Walker2dV4 => {
                let (z, angle) = (qpos[1], qpos[2]);
                0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0
            }
            EnvId::AntV4 => {
                let finite = qpos.iter().chain(qvel).all(|s| s.is_finite());
                finite && 0.2 <= qpos[2] && qpos[2] <= 1.0
            }
        }
    }

    fn after_reset(&mut self) {
        self.sim.forward();
        self.sim.clear_warnings();
        self.progress_x = self.progress_coordinate();
    }
}

impl Plant for GymPlant {
    fn env_name(&self) -> &'static str {
        self.spec.id.name()
    }
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim
    }
    fn act_dim(&self) -> usize {
        self.sim.nu()
    }
    fn action_low(&self) -> &[f64] {
        &self.low
    }
    fn action_high(&self) -> &[f64] {
        &self.high
    }
    fn actuator_name(&self, index: usize) -> String {
        self.sim.actuator_label(index)
    }
    fn period(&self) -> ControlPeriod {
        self.period
    }
    fn set_timestep(&mut self, timestep: f64) -> Result<(), PlantError> {
        self.period = ControlPeriod::new(timestep, self.spec.frame_skip)?;
        self.sim.set_timestep(timestep);
        Ok(())
    }
    fn time(&self) -> f64 {
        self.sim.time()
    }

    fn reset_from_seed(&mut self, seed: u64) {
        let mut rng = Rng::new(seed, Stream::ResetNoise);
        let s = self.spec.reset_noise_scale;
        self.sim.reset_data();
        let qpos0 = self.sim.qpos0().to_vec();
        for (q, q0) in self.sim.qpos_mut().iter_mut().zip(qpos0) {
            *q = q0 + rng.uniform_in(-s, s);
        }
        for v in self.sim.qvel_mut() {
            *v = match self.spec.velocity_noise {
                VelocityNoise::Uniform => rng.uniform_in(-s, s),
                VelocityNoise::Normal => s * rng.standard_normal(),
            };
        }
        self.after_reset();
    }

    fn reset_to(&mut self, init: &InitialState) -> Result<(), PlantError> {
        init.check(self.env_name(), self.sim.nq(), self.sim.nv())?;
        self.sim.reset_data();
        self.sim.qpos_mut().copy_from_slice(&init.qpos);
        self.sim.qvel_mut().copy_from_slice(&init.qvel);
        self.after_reset();
        Ok(())
    }

    fn joint_state(&self) -> InitialState {
        InitialState { qpos: self.sim.qpos().to_vec(), qvel: self.sim.qvel().to_vec() }
    }

    fn observe(&self, out: &mut [f64]) {
        let positions = &self.sim.qpos()[self.spec.obs_skip_qpos..];
        let (head, tail) = out.split_at_mut(positions.len());
        head.copy_from_slice(positions);
        match self.spec.obs_clip_qvel {
            Some(c) => tail.iter_mut().zip(self.sim.qvel()).for_each(|(o, v)| *o = v.clamp(-c, c)),
            None => tail.copy_from_slice(self.sim.qvel()),
        }
    }

    fn step(&mut self, action: &[f64], held: f64, mode: Integration) -> StepOutcome {
        debug_assert_eq!(action.len(), self.act_dim());
        self.sim.ctrl_mut().copy_from_slice(action);
        let x_before = self.progress_x;
        let plan = plan_substeps(&self.period, held, mode);
        let own = self.period.timestep();
        self.sim.integrate(own, plan.steps, plan.step);
        if plan.remainder > 0.0 {
            self.sim.integrate(own, 1, plan.remainder);
        }
        // A zero-length hold moves nothing. Reading the coordinate anyway would read Ant's
        // xpos, derived data that a restored snapshot does not refresh: it would still hold
        // whatever this plant simulated before the restore.
        let moved = plan.steps > 0 || plan.remainder > 0.0;
        let x_after = if moved { self.progress_coordinate() } else { x_before };
        self.progress_x = x_after;
        // The velocity term uses the held duration; a zero-length hold moves nothing.
        let x_velocity = if held > 0.0 { (x_after - x_before) / held } else { 0.0 };
        let ctrl_cost = self.spec.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
        let (reward, terminated) = match self.spec.id {
            EnvId::HalfCheetahV4 => (1.0 * x_velocity - ctrl_cost, false),
            // healthy_reward is 1.0 whether or not healthy, as terminate_when_unhealthy=True.
            _ => (x_velocity + 1.0 - ctrl_cost, !self.is_healthy()),
        };
        StepOutcome { reward, terminated }
    }

    fn new_snapshot(&self) -> Snapshot {
        Snapshot { values: vec![0.0; self.sim.state_size() + 1] }
    }

    fn save(&self, into: &mut Snapshot) {
        let (state, extra) = into.values.split_at_mut(self.sim.state_size());
        self.sim.get_state(state);
        extra[0] = self.progress_x;
    }

    fn restore(&mut self, from: &Snapshot) {
        let (state, extra) = from.values.split_at(self.sim.state_size());
        self.sim.set_state(state);
        self.progress_x = extra[0];
    }

    fn divergences(&self) -> u64 {
        self.sim.divergences()
    }
}
