//! `zo timing`: the machine's timing report.

use std::path::PathBuf;

use clap::Args;

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo timing                                   # sleep, spin:100, busy; each with and without SCHED_FIFO\n  \
    zo timing --wait spin:50,spin:300 --fifo on --cpu 1 --plot timing.svg --hdr-log timing.hlog\n  \
    zo timing --stress-cpus 2 --json            # the same under a stress-ng CPU load\n\n\
    Each strategy's thread waits for absolute CLOCK_MONOTONIC deadlines one period apart: `sleep`\n\
    sleeps (clock_nanosleep) to the deadline, `spin:US` sleeps to US microseconds before it and\n\
    spins, `busy` spins the whole period. Lateness = wake time - deadline; a miss is a wake a full\n\
    period or more late; CPU busy = the thread's CPU time over its wall time. The strategies run\n\
    in interleaved blocks (--block periods each, in turn, the first rotating every round), so the\n\
    host's preemptions fall on all of them alike: compare them within one run, not across runs.\n\
    cyclictest (Debian's rt-tests), when installed, takes its turn in the rotation at the same\n\
    period (SCHED_FIFO 80, mlockall) as the machine's own reference. Every thread asks for 1 ns\n\
    timer slack; refusals (SCHED_FIFO without privileges) are reported, not fatal.")]
pub struct TimingArgs {
    /// Period in microseconds.
    #[arg(long, default_value_t = 1000.0)]
    pub period_us: f64,
    /// Periods per strategy, in blocks of --block.
    #[arg(long, default_value_t = 10_000)]
    pub periods: u64,
    /// Periods per turn: each strategy runs this many, then the next takes its turn.
    #[arg(long, default_value_t = 500)]
    pub block: u64,
    /// Wait strategies: sleep, spin:MICROSECONDS (sleep to that margin before the deadline,
    /// then spin), busy.
    #[arg(long, value_delimiter = ',', default_value = "sleep,spin:100,busy")]
    pub wait: Vec<adversary::wait_study::Wait>,
    /// SCHED_FIFO (priority 50) for the waiting threads: on, off, or both (each wait twice).
    #[arg(long, default_value = "both")]
    pub fifo: Toggle,
    /// Also measure every strategy pinned to this CPU, beside unpinned.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// cyclictest as the machine's reference: auto (when installed), on (required), off.
    #[arg(long, default_value = "auto")]
    pub cyclictest: WhenInstalled,
    /// Background load for the whole run: stress-ng with this many CPU workers (needs stress-ng).
    #[arg(long, value_name = "N")]
    pub stress_cpus: Option<usize>,
    /// Latency by percentile, one line per strategy: SVG or PNG, as the extension says
    /// (repeat for both).
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub plot: Vec<PathBuf>,
    /// Every block's histogram in HdrHistogram's interval log format (values in ns, one tag per
    /// strategy), readable by HdrHistogram's own log tools.
    #[arg(long, value_name = "FILE.hlog")]
    pub hdr_log: Option<PathBuf>,
    /// Measure nothing: redraw --plot from an interval log a past run wrote (--hdr-log).
    #[arg(long, value_name = "FILE.hlog", conflicts_with = "hdr_log")]
    pub replot: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// A setting measured on, off, or both ways.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Toggle {
    On,
    Off,
    Both,
}

/// An optional reference: used when available, required, or not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WhenInstalled {
    Auto,
    On,
    Off,
}
