//! Measurements behind `zo bench attack`: where a candidate rollout's time goes, against
//! bare MuJoCo stepping of the same trajectory measured in the same run.

use std::time::Duration;

use controller::BundlePolicy;
use plant_sim::bench::bare_physics_seconds;
use plant_sim::{AnyPlant, EnvRef, InitialState};
use serde::{Deserialize, Serialize};

use crate::objective::Reward;
use crate::replay::replay;
use crate::search::{AttackConfig, AttackError, optimize};

/// Microseconds per candidate rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutCost {
    pub physics: f64,
    pub policy: f64,
    pub pgd: f64,
    pub optimizer: f64,
    pub restore: f64,
    /// Everything else (commits, set-up, bookkeeping).
    pub other: f64,
    pub total: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttackBench {
    pub env: String,
    pub threat: String,
    pub tau: usize,
    pub budget: usize,
    pub partitions: usize,
    pub rollouts: usize,
    pub steps_per_rollout: f64,
    pub per_rollout_us: RolloutCost,
    /// frame_skip × bare `mj_step` for the same number of control steps, µs per rollout
    /// (median of 5 passes over the committed trajectory's actions).
    pub bare_physics_us: f64,
    /// total ÷ bare physics.
    pub ratio: f64,
    /// Shadow replays per candidate of a robust search (0: nominal); the per-rollout figures
    /// are then per candidate, and bare physics covers every step its rollouts simulate.
    pub robust_draws: usize,
}

fn us(d: Duration, n: usize) -> f64 {
    d.as_secs_f64() * 1e6 / n as f64
}

/// Runs the search on one thread for `cfg.steps` steps and splits its time.
pub fn bench_attack(
    env: impl Into<EnvRef>,
    victim: &BundlePolicy,
    sha256: &str,
    cfg: &AttackConfig,
) -> Result<AttackBench, AttackError> {
    let cfg = AttackConfig { threads: 1, ..cfg.clone() };
    let env = env.into();
    let outcome = optimize(&env, victim, sha256, &cfg, &Reward, |_| {})?;
    let n = outcome.rollouts;
    let t = &outcome.timers;
    let total = us(outcome.wall, n);
    let parts = [us(t.physics, n), us(t.policy, n), us(t.pgd, n), us(outcome.optimizer, n), us(t.restore, n)];
    let steps_per_rollout = t.steps as f64 / n as f64;

    let mut plant = AnyPlant::new(&env)?;
    let episode = replay(&mut plant, victim, &outcome.schedule)?;
    let h = &outcome.schedule.header.initial_state;
    let init = InitialState { qpos: h.qpos.clone(), qvel: h.qvel.clone() };
    let mut passes =
        (0..5).map(|_| bare_physics_seconds(&mut plant, &init, &episode.actions)).collect::<Result<Vec<_>, _>>()?;
    passes.sort_by(f64::total_cmp);
    let bare_per_step = passes[2] / episode.actions.len().max(1) as f64;
    let bare_physics_us = bare_per_step * 1e6 * steps_per_rollout;
    Ok(AttackBench {
        env: plant_sim::Plant::env_name(&plant).to_string(),
        threat: cfg.threat.as_str().to_string(),
        tau: cfg.tau,
        budget: cfg.budget,
        partitions: cfg.steps.div_ceil(cfg.tau),
        rollouts: n,
        steps_per_rollout,
        per_rollout_us: RolloutCost {
            physics: parts[0],
            policy: parts[1],
            pgd: parts[2],
            optimizer: parts[3],
            restore: parts[4],
            other: total - parts.iter().sum::<f64>(),
            total,
        },
        bare_physics_us,
        ratio: total / bare_physics_us,
        robust_draws: cfg.robust.as_ref().map_or(0, |r| r.draws),
    })
}
