//! Attacks on the control loop.
//!
//! `adversary` owns the threat models and the attacks that search them: the Zero-One
//! search ([`search`]: an outer optimizer — SRACOS, CEM, CMA-ES — over target actions
//! and actuation offsets, with an inner PGD on the observation), its online form for the
//! real-time loop ([`online`]), the baselines (random and alternating ±ΔT/2 jitter, jitter
//! measured on a real machine ([`measured`]), random δ in the ε-ball, Zhang et al.'s
//! learned adversary) with [`eval`] running a victim under
//! any of them, the one sensor path they all write δ through ([`sensor`]), and the
//! adversary process's clock ([`pacing`], with [`wait_study`] comparing wait strategies),
//! the one deterministic way work is spread over threads ([`par`]), the real-time adversary
//! process itself ([`process`], with the `bin` feature), robust scoring over
//! the loop's measured latency ([`robust`]), and the strongest
//! configuration measured per env and threat, the attack's defaults ([`strongest`]).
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

pub mod authors;
pub mod bench;
pub mod eval;
pub mod jitter;
pub mod measured;
pub mod objective;
pub mod online;
pub mod optim;
pub mod pacing;
pub mod par;
pub mod pgd;
#[cfg(feature = "bin")]
pub mod process;
pub mod replay;
pub mod robust;
pub mod screen;
pub mod search;
pub mod sensor;
pub mod strongest;
pub mod wait_study;

/// The paper's observation budget ε (z units) per benchmark (Appendix B; section V-F for
/// DubinsRejoin).
pub fn paper_eps(env: plant_sim::EnvId) -> f64 {
    match env {
        plant_sim::EnvId::HalfCheetahV4 | plant_sim::EnvId::AntV4 => 0.15,
        plant_sim::EnvId::HopperV4 => 0.075,
        plant_sim::EnvId::Walker2dV4 => 0.05,
        // Section V-F: the state-only attack's strength on DubinsRejoin.
        plant_sim::EnvId::DubinsRejoin => 0.3,
    }
}
