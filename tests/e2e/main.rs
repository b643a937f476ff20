//! Workspace-level tests against implementations nobody here wrote.

mod atla_clean;
mod gym_parity;
