//! What the three real-time processes share as programs: how they fail and exit (2 for bad
//! input, 1 at run time, as every `zo` command), and how their `--wait` flags read.

use crate::ipc::WaitStrategy;

/// A process's failure: bad input (exit 2, nothing started) or at run time (exit 1).
#[derive(Debug)]
pub enum Failure {
    BadInput(anyhow::Error),
    Runtime(anyhow::Error),
}

impl<E: Into<anyhow::Error>> From<E> for Failure {
    fn from(e: E) -> Failure {
        Failure::Runtime(e.into())
    }
}

/// Prints a failure as `NAME: error: …` with its cause chain and maps it to the exit code.
pub fn exit(name: &str, result: Result<(), Failure>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(Failure::BadInput(e)) => {
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::from(2)
        }
        Err(Failure::Runtime(e)) => {
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

/// The wait that `--wait poll|event` and `--poll-window-us` name.
pub fn wait_strategy(wait: &str, poll_window_us: f64) -> WaitStrategy {
    match wait {
        "event" => WaitStrategy::Event,
        _ => WaitStrategy::poll(poll_window_us),
    }
}
