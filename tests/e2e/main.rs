//! Workspace-level tests against implementations nobody here wrote.

mod atla_fidelity;

mod gym_parity;
