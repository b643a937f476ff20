//! Workspace-level tests against implementations nobody here wrote.

mod gym_parity;
