//! `zo`: the command line of the Zero-One testbed. Parsing lives in `cli`, each command in
//! its own module; this file only maps errors to exit codes (2 bad input, 1 failure).

mod bench;
mod bench_realtime;
mod chart;
mod cli;
mod eval;
mod failure;
mod import;
mod input;
mod live;
mod optimize;
mod output;
mod policy_io;
mod progress;
mod replay;
mod report;
mod rollout;
mod strongest;
mod study;
mod timing;
mod train;

use std::process::ExitCode;

use clap::Parser;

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
