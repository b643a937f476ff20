//! Workspace-level tests against implementations nobody here wrote.

mod atla_checkpoints;
mod atla_fidelity;
mod benchmark_functions;
mod cma_vs_pycma;
mod default_victims;
mod docs_links;

mod gym_parity;
mod paper_protocol;
mod saferl_parity;
mod skips;
mod sracos_vs_zoopt;
mod zero_one_atla;
