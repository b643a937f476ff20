//! Workspace-level tests against implementations nobody here wrote.

mod atla_fidelity;
mod default_victims;

mod gym_parity;
mod paper_protocol;
mod sracos_vs_zoopt;
mod zero_one_atla;
