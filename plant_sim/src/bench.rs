//! Measurements behind `zo bench plant`: the wrapper against bare `mj_step` on the same
//! model in the same run, and the cost of snapshot + restore.
//!
//! Raw and wrapped loops alternate in short blocks so that drift in machine load hits
//! both alike; the reported figure is the median over blocks.

use std::time::Instant;

use schedules::rng::{Rng, Stream};
use serde::Serialize;

use crate::mujoco::Sim;
use crate::{EnvId, GymPlant, Plant, PlantError, assets};

#[derive(Debug, Clone, Serialize)]
pub struct PlantBench {
    pub env: &'static str,
    /// Control steps per second through `Plant::step_nominal` (obs and reward included).
    pub steps_per_s: f64,
    /// The same count of frame_skip × `mj_step` on a bare model, per second.
    pub raw_steps_per_s: f64,
    /// Wrapper time ÷ raw time − 1 (median over blocks).
    pub overhead: f64,
    /// One `save` plus one `restore`, in microseconds (median over blocks).
    pub snapshot_restore_us: f64,
    pub blocks: usize,
    pub steps_per_block: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Benchmarks one environment: `blocks` alternating blocks of `steps_per_block` steps.
pub fn bench_plant(
    env: EnvId,
    blocks: usize,
    steps_per_block: usize,
) -> Result<PlantBench, PlantError> {
    let mut plant = GymPlant::new(env)?;
    let path = assets::model_path(env.spec())?;
    let mut raw = Sim::load(&path).map_err(|msg| PlantError::ModelCompile { path, msg })?;
    let frame_skip = env.spec().frame_skip;
    let mut rng = Rng::new(0, Stream::Actions);
    let actions: Vec<Vec<f64>> = (0..steps_per_block)
        .map(|_| {
            (0..plant.act_dim())
                .map(|j| rng.uniform_in(plant.action_low()[j], plant.action_high()[j]))
                .collect()
        })
        .collect();
    let mut obs = vec![0.0; plant.obs_dim()];
    let mut snap = plant.new_snapshot();
    let (mut ratios, mut wrapped_s, mut raw_s, mut restore_us) = (vec![], 0.0, 0.0, vec![]);
    let mut sink = 0.0;
    for _ in 0..blocks {
        plant.reset_from_seed(0);
        let start = plant.joint_state();
        let t = Instant::now();
        for a in &actions {
            let out = plant.step_nominal(a);
            plant.observe(&mut obs);
            sink += out.reward + obs[0];
        }
        let w = t.elapsed().as_secs_f64();

        // Same start as the wrapped loop, so both integrate the same trajectory.
        raw.reset_data();
        raw.qpos_mut().copy_from_slice(&start.qpos);
        raw.qvel_mut().copy_from_slice(&start.qvel);
        raw.forward();
        let t = Instant::now();
        for a in &actions {
            raw.ctrl_mut().copy_from_slice(a);
            for _ in 0..frame_skip {
                raw.step();
            }
            sink += raw.qpos()[0];
        }
        let r = t.elapsed().as_secs_f64();
        ratios.push(w / r);
        wrapped_s += w;
        raw_s += r;

        const REPS: usize = 2000;
        let t = Instant::now();
        for _ in 0..REPS {
            plant.save(&mut snap);
            plant.restore(std::hint::black_box(&snap));
        }
        restore_us.push(t.elapsed().as_secs_f64() * 1e6 / REPS as f64);
    }
    std::hint::black_box(sink);
    let n = (blocks * steps_per_block) as f64;
    Ok(PlantBench {
        env: env.name(),
        steps_per_s: n / wrapped_s,
        raw_steps_per_s: n / raw_s,
        overhead: median(ratios) - 1.0,
        snapshot_restore_us: median(restore_us),
        blocks,
        steps_per_block,
    })
}
