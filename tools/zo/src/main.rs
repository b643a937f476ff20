//! `zo`: the command line of the Zero-One testbed. It parses (`zo_tools::cli`) and calls the
//! command's entry point in the `zo_tools` library; this file only maps errors to exit
//! codes (2 bad input, 1 failure).

use std::process::ExitCode;

use clap::Parser;
use zo_tools::{bench, cli, eval, import, live, optimize, recover, replay, report, rollout, study, timing, train};

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    let result = match cli.command {
        cli::Command::Rollout(args) => rollout::run(args),
        cli::Command::ImportAtla(args) => import::run(args),
        cli::Command::ImportSb3(args) => import::run_sb3(args),
        cli::Command::Eval(args) => eval::run(args),
        cli::Command::Optimize(args) => optimize::run(args),
        cli::Command::Train(args) => train::run(args),
        cli::Command::Timing(args) => timing::run(args),
        cli::Command::Study(cli::StudyCommand::Jitter(args)) => study::jitter(args),
        cli::Command::Replay(args) => replay::run(args),
        cli::Command::Live(args) => live::run(args),
        cli::Command::Recover(args) => recover::run(args),
        cli::Command::Bench(args) => bench::run(args),
        cli::Command::Report(cli::ReportCommand::Paper(args)) => report::paper(args),
        cli::Command::Report(cli::ReportCommand::Merge(args)) => report::merge(args),
        cli::Command::Report(cli::ReportCommand::Dubins(args)) => report::dubins(args),
        cli::Command::Report(cli::ReportCommand::Strength(args)) => report::strength(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("zo: error: {failure}");
            failure.exit_code()
        }
    }
}
