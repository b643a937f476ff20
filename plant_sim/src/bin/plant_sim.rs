//! The plant process (MuJoCo and simulated time): parses its flags and serves the run
//! ([`plant_sim::process`]) until the adversary stops it.

use clap::Parser;
use plant_sim::process::{Args, run};

fn main() -> std::process::ExitCode {
    let result = schedules::process::die_with_parent().and_then(|()| run(&Args::parse()));
    let result = result.inspect_err(|failure| eprintln!("plant_sim: error: {failure}"));
    result.map_or_else(|failure| failure.exit_code(), |()| std::process::ExitCode::SUCCESS)
}
