//! Attacks on the control loop.
//!
//! `adversary` owns the threat models and the attacks that search them. Today that is
//! the timing threat's named baselines (DESIGN §3): uniformly random actuation offsets
//! and the alternating ±ΔT/2 pattern. The Zero-One search (SRACOS, CEM, random outer
//! search with an inner PGD on the observation) and its real-time process come next.
//!
//! Attacks produce offsets and perturbations; they never touch the plant's state, and
//! they never print.
//!
//! ```
//! use adversary::jitter;
//! use schedules::timing::ControlPeriod;
//! let period = ControlPeriod::new(0.002, 4).unwrap(); // Hopper, ΔT = 8 ms
//! let gamma = jitter::alternating(&period, 3);
//! assert_eq!(gamma, vec![0.0, -0.004, 0.004, -0.004]);
//! ```

pub mod jitter;
