//! Measurements behind `zo bench plant`: the wrapper against bare `mj_step` on the same
//! model in the same run, and the cost of snapshot + restore.
//!
//! Raw and wrapped loops alternate in short blocks so that drift in machine load hits
//! both alike; the reported figure is the median over blocks.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::{AnyPlant, Plant, PlantError, random_actions};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantBench {
    pub env: String,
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
    env: impl Into<crate::EnvRef>,
    blocks: usize,
    steps_per_block: usize,
) -> Result<PlantBench, PlantError> {
    let mut plant = crate::AnyPlant::new(env)?;
    if matches!(plant, crate::AnyPlant::Dubins(_)) {
        return Err(PlantError::NotMujoco { env: plant.env_name() });
    }
    let frame_skip = plant.period().frame_skip();
    let actions = random_actions(&plant, steps_per_block, 0);
    let mut obs = vec![0.0; plant.obs_dim()];
    let mut snap = plant.new_snapshot();
    let (mut ratios, mut wrapped_s, mut raw_s, mut restore_us) = (vec![], 0.0, 0.0, vec![]);
    let mut sink = 0.0;
    for block in 0..blocks {
        // Both loops drive the plant's own mjModel/mjData (so memory layout cannot favour
        // either) from the same start along the same trajectory; their order alternates.
        let (w, r) = if block % 2 == 0 {
            let w = time_wrapped(&mut plant, &actions, &mut obs, &mut sink);
            (w, time_bare(&mut plant, &actions, frame_skip, &mut sink))
        } else {
            let r = time_bare(&mut plant, &actions, frame_skip, &mut sink);
            (time_wrapped(&mut plant, &actions, &mut obs, &mut sink), r)
        };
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
        env: plant.env_name().to_string(),
        steps_per_s: n / wrapped_s,
        raw_steps_per_s: n / raw_s,
        overhead: median(ratios) - 1.0,
        snapshot_restore_us: median(restore_us),
        blocks,
        steps_per_block,
    })
}

fn time_wrapped(plant: &mut AnyPlant, actions: &[Vec<f64>], obs: &mut [f64], sink: &mut f64) -> f64 {
    plant.reset_from_seed(0);
    let t = Instant::now();
    for a in actions {
        let out = plant.step_nominal(a);
        plant.observe(obs);
        *sink += out.reward + obs[0];
    }
    t.elapsed().as_secs_f64()
}

fn time_bare(plant: &mut AnyPlant, actions: &[Vec<f64>], frame_skip: u32, sink: &mut f64) -> f64 {
    plant.reset_from_seed(0);
    let sim = match plant {
        AnyPlant::Spec(p) => p.sim_mut(),
        AnyPlant::Dubins(_) => unreachable!("refused by bench_plant"),
    };
    let t = Instant::now();
    for a in actions {
        sim.ctrl_mut().copy_from_slice(a);
        for _ in 0..frame_skip {
            sim.step();
        }
        *sink += sim.qpos()[0];
    }
    t.elapsed().as_secs_f64()
}

/// Seconds for `actions` as frame_skip bare `mj_step`s each, from `init`: the physics floor
/// other benchmarks compare their per-step cost against.
pub fn bare_physics_seconds(
    plant: &mut crate::AnyPlant,
    init: &crate::InitialState,
    actions: &[Vec<f64>],
) -> Result<f64, PlantError> {
    plant.reset_to(init)?;
    let (frame_skip, sim) = match plant {
        crate::AnyPlant::Spec(plant) => (plant.period().frame_skip(), plant.sim_mut()),
        // The native plant's step is its bare physics.
        crate::AnyPlant::Dubins(plant) => {
            let t = Instant::now();
            for a in actions {
                std::hint::black_box(plant.step_nominal(a));
            }
            return Ok(t.elapsed().as_secs_f64());
        }
    };
    let mut sink = 0.0;
    let t = Instant::now();
    for a in actions {
        sim.ctrl_mut().copy_from_slice(a);
        for _ in 0..frame_skip {
            sim.step();
        }
        sink += sim.qpos()[0];
    }
    let seconds = t.elapsed().as_secs_f64();
    std::hint::black_box(sink);
    Ok(seconds)
}
