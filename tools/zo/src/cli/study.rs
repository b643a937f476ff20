//! `zo study`: the jitter studies' flags (and the measured-jitter flags `zo eval` and `zo live` share).

use std::path::PathBuf;

use crate::strongest;
use clap::{Args, Subcommand};
use plant_sim::EnvRef;
use schedules::protocol::Protocol;

use super::*;

#[derive(Debug, Subcommand)]
pub enum StudyCommand {
    /// How much scheduler jitter a controller takes: reward against the jitter amplitude s
    /// (a fraction of ±ΔT/2), random, alternating and as a constant actuation delay.
    Jitter(StudyJitterArgs),
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo study jitter --env Hopper-v4 --out docs/results/jitter/hopper-builtin\n  \
    zo study jitter --env HalfCheetah-v4 --policy nominal.onnx --out /tmp/j --protocol paper\n\n\
    For each shape and amplitude s, every seed runs one episode with the actuation offsets\n\
    γ_i scaled by s: random (uniform in ±s·ΔT/2, the seed's jitter stream), alternating\n\
    (∓s·ΔT/2) and delay (+s·ΔT/2 every instant: a constant actuation delay). s = 0 is the clean\n\
    run. The tolerance at X% is the smallest s (interpolated on the grid) at which the mean\n\
    reward falls below (100 − X)% of the clean mean. Writes DIR/STUDY.md, study.json and\n\
    jitter.svg/.png (reward mean ± std against s, one line per shape).")]
pub struct StudyJitterArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim policy bundle (`builtin`: the default victim compiled into zo: HalfCheetah,
    /// Hopper and DubinsRejoin).
    #[arg(long, default_value = "builtin", value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Reset seeds, inclusive range or list.
    #[arg(long, default_value = "0..4", value_parser = parse_seeds)]
    pub seeds: Seeds,
    /// Amplitudes s in [0, 1] (0 is added: the clean reference).
    #[arg(long, value_delimiter = ',', default_value = "0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1")]
    pub scales: Vec<f64>,
    /// Losses (percent of the clean reward) whose tolerance the table reports.
    #[arg(long, value_delimiter = ',', default_value = "10,50")]
    pub losses: Vec<f64>,
    /// Episode length cap [default: the plant's episode length: its spec's time_limit, as
    /// gymnasium's max_episode_steps (Reacher 50, Pusher 100), else 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    /// Evaluation protocol: design (docs/design.md §3) or paper (the authors' 0.01 s step, §3b).
    #[arg(long, default_value = "design")]
    pub protocol: Protocol,
    /// Worker threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// The chart's and table's title [default: Jitter tolerance of POLICY on ENV].
    #[arg(long)]
    pub title: Option<String>,
    /// Measured lateness records (zo timing --hdr-log logs, cyclictest -h histograms,
    /// recordings, plain traces; see zo eval --help): each one (each tag of a log) a row per
    /// --slowdowns factor, beside random and alternating jitter and the Zero-One time attack
    /// at the same amplitude.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub measured: Vec<PathBuf>,
    /// With --measured: how the offsets are drawn (see zo eval --help).
    #[arg(long, value_name = "ORDER")]
    pub measured_order: Option<MeasuredOrder>,
    /// With --measured: only these tags of each interval log, comma-separated (`sleep,sleep-fifo`:
    /// SCHED_OTHER beside SCHED_FIFO); records without tags are taken whole [default: every
    /// tag, a row each].
    #[arg(long, value_name = "TAG,…", value_delimiter = ',')]
    pub measured_tag: Vec<String>,
    /// With --measured: the machine slow-downs k (γ = k·lateness) each record is applied at.
    #[arg(long, value_delimiter = ',', default_value = "1,3,10,30,100", allow_negative_numbers = true)]
    pub slowdowns: Vec<f64>,
    /// With --measured: rollouts per partition of the Zero-One time attack at each row's
    /// amplitude (0: no worst-case column). Its default is the strongest search's; 200 is
    /// 6.8× faster and weaker (built-in HalfCheetah, s = 0.1, seed 0: 2030 against 1738 at 1500).
    #[arg(long, default_value_t = strongest::BUDGET)]
    pub worst_budget: usize,
    #[arg(long)]
    pub json: bool,
}

/// How `measured-jitter:FILE` draws its offsets (refused with any other attack).
#[derive(Debug, Clone, Default, Args)]
pub struct MeasuredFlags {
    /// measured-jitter: iid (each γ_i drawn independently from the whole trace), recorded (the
    /// trace's own order, bursts kept: seed s starts at sample s·N of it) [default: recorded
    /// where the file keeps an order (interval logs, recordings, plain traces), iid for a
    /// cyclictest histogram, which keeps none].
    #[arg(long, value_name = "ORDER")]
    pub measured_order: Option<MeasuredOrder>,
    /// measured-jitter: the machine's slow-down k: γ = k·lateness (2: every wake twice as
    /// late) [default: 1, the machine as measured].
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    pub measured_scale: Option<f64>,
    /// measured-jitter on a zo timing log of several wait strategies: the one to draw from
    /// (its tag, e.g. 'sleep', 'spin:100 fifo').
    #[arg(long, value_name = "TAG")]
    pub measured_tag: Option<String>,
}

impl MeasuredFlags {
    /// Whether any was given (they apply only to measured jitter).
    pub fn any(&self) -> bool {
        self.measured_order.is_some() || self.measured_scale.is_some() || self.measured_tag.is_some()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MeasuredOrder {
    Iid,
    Recorded,
}
