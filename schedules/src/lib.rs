//! The contract that the plant, the controller and the adversary share.
//!
//! Everything two parts of the testbed must agree on lives here and nowhere else: the
//! timing model of the threat γ (which instant each action is applied at, how long it is
//! held, how a held duration is cut into integrator steps), and the project's seeded RNG
//! (so that "seed 3" means the same initial state and the same random baseline in every
//! tool), the two evaluation protocols (ours and the paper authors', `protocol`), the
//! schedule file format that carries an attack from the offline search to
//! replay (validated on load, bit-exact round trip), and, behind the `ipc` feature, the
//! real-time loop's one clock and way to wait for an instant (`clock`), its message types,
//! iceoryx2 endpoints and waits for messages (`ipc`), and the controller's side of them as a
//! contract any program can keep (`contract`); behind `process`, what the programs share as
//! programs (failures, exit codes, `process`).
//!
//! Apart from `clock` and `ipc` it knows nothing of MuJoCo, ONNX or wall clocks: it is pure arithmetic,
//! so offline search and real-time replay compute identical instants.
//!
//! ```
//! use schedules::timing::{hold_durations, ControlPeriod};
//! let period = ControlPeriod::new(0.01, 5).unwrap(); // HalfCheetah: ΔT = 0.05 s
//! let gamma = [0.0, 0.025, -0.025];                  // γ_0 = 0, then the window's edges
//! let d = hold_durations(&period, &gamma).unwrap();
//! assert!((d[0] - 0.075).abs() < 1e-15);              // 1.5ΔT ...
//! assert_eq!(d[1], 0.0);                             // ... then a zero-length hold
//! ```

#[cfg(feature = "ipc")]
pub mod clock;
#[cfg(feature = "ipc")]
pub mod contract;
#[cfg(feature = "ipc")]
pub mod floor;
#[cfg(feature = "ipc")]
pub mod ipc;
pub mod names;
#[cfg(feature = "process")]
pub mod process;
pub mod protocol;
pub mod rng;
pub mod schedule;
pub mod spool;
pub mod summary;
pub mod timing;
pub mod tuning;
