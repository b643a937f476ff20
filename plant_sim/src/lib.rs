//! The plants under attack.
//!
//! `plant_sim` owns simulated physics and simulated time: gymnasium 1.4's
//! `HalfCheetah-v4`, `Hopper-v4`, `Walker2d-v4` and `Ant-v4` on libmujoco 3.17.0, each
//! its shipped spec file run by [`SpecPlant`] (as any robot a user describes is), and
//! SafeRL's 2-D Dubins rejoin task, natively ([`DubinsRejoin`]), both
//! behind the [`Plant`] interface (reset from a seed or a joint state, observe, step for a
//! held duration, snapshot/restore, reward, termination); [`AnyPlant`] picks one by
//! [`EnvId`] at run time. A step
//! integrates exactly the duration the timing model of [`schedules::timing`] assigns it,
//! so an offset actuation instant γ is a plain argument, and γ ≡ 0 is the benchmark bit
//! for bit. [`rollout`] drives a whole episode from an action source and offsets.
//!
//! Its plants do not know about policies, perturbations or wall clocks: those belong to
//! `controller`, `adversary` and the real-time loop. The one exception is the plant
//! process's own loop ([`process`], with the `bin` feature: it serves a run over IPC).
//!
//! ```no_run
//! use plant_sim::{AnyPlant, EnvId, Plant};
//! let mut plant = AnyPlant::new(EnvId::HalfCheetahV4)?;
//! plant.reset_from_seed(3);
//! let out = plant.step_nominal(&[0.0; 6]);
//! println!("reward {}", out.reward);
//! # Ok::<(), plant_sim::PlantError>(())
//! ```

mod any;
mod assets;
pub mod bench;
pub mod dubins;
mod env;
mod error;
mod mujoco;
mod plant;
#[cfg(feature = "bin")]
pub mod process;
pub mod protocol;
pub mod rk45;
pub mod rollout;
pub mod scene;
pub mod spec;
mod spec_plant;

pub use any::AnyPlant;
pub use assets::{GYMNASIUM_MODELS, MODELS_DIR_VAR, model_path, models_dir};
pub use dubins::DubinsRejoin;
pub use env::{BuiltinModel, EnvId, EnvRef};
pub use error::PlantError;
pub use mujoco::mujoco_version;
pub use plant::{InitialState, Plant, Snapshot, StepOutcome, random_actions};
pub use protocol::{EpisodeKind, Termination, authors_done};
pub use rollout::{Episode, rollout, rollout_until};
pub use spec_plant::{MAX_ACT_WIDTH, MAX_OBS_WIDTH, SpecPlant};
