//! The adversary process (the compromised scheduler and sensor path): parses its flags,
//! runs the episode ([`adversary::process`]) and prints the stopping line and one JSON
//! summary on stdout.

use adversary::process::{Args, STOPPING_LINE, run};
use clap::Parser;

fn main() -> std::process::ExitCode {
    let stopping = || {
        println!("{STOPPING_LINE}");
        std::io::Write::flush(&mut std::io::stdout())
    };
    let result =
        schedules::process::die_with_parent().and_then(|()| run(&Args::parse(), stopping)).and_then(|summary| {
            let line = serde_json::to_string(&summary).map_err(anyhow::Error::from)?;
            println!("{line}");
            Ok(())
        });
    let result = result.inspect_err(|failure| eprintln!("adversary: error: {failure}"));
    result.map_or_else(|failure| failure.exit_code(), |()| std::process::ExitCode::SUCCESS)
}
