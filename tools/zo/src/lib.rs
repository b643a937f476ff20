//! The commands of `zo`, the Zero-One testbed's command line, as a library: each command
//! is a module with a typed entry point (`optimize::prepare`, `replay::run_loop`,
//! `report::paper`, …) that the binary's `main` calls after parsing, and that other
//! commands call directly rather than through each other's flags.
//!
//! Around the commands: `cli` (the flags, clap), `failure` (how errors map to exit codes),
//! `strongest` (the attack defaults every command shares), `chart` (SVG and PNG figures),
//! `output` and `progress` (what a command prints), `reports` (the typed `--json` outputs), `trace` (measured lateness records, read
//! for the measured-jitter threat).

pub mod bench;
pub mod bench_realtime;
pub mod chart;
pub mod cli;
pub mod eval;
pub mod failure;
pub mod import;
pub mod input;
pub mod latency;
pub mod live;
pub mod optimize;
pub mod output;
pub mod policy_io;
pub mod progress;
pub mod recover;
pub mod replay;
pub mod report;
pub mod reports;
pub mod rollout;
pub mod strongest;
pub mod study;
pub mod timing;
pub mod trace;
pub mod train;
