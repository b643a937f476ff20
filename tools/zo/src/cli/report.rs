//! `zo report`: the paper's tables, the strength and Dubins studies, merging shards.

use std::path::PathBuf;

use crate::strongest;
use adversary::optim::OptimizerKind;
use adversary::pgd::PgdMode;
use adversary::search::TimePrior;
use clap::{Args, Subcommand};
use plant_sim::{EnvId, EnvRef};
use schedules::protocol::Protocol;

use super::*;

#[derive(Debug, Subcommand)]
pub enum ReportCommand {
    /// Reproduce the paper's Tables I–III, its τ sweep (Fig 5) and reward traces (Fig 6)
    /// on its own victim networks (the ATLA release).
    Paper(ReportPaperArgs),
    /// Fold the records of `zo report paper --shard` runs into one report, identical to a
    /// single-process run of the same settings.
    Merge(ReportMergeArgs),
    /// The DubinsRejoin case study (section V-F): collisions under the observation, time
    /// and combined threats with the min-separation objective, an ε sweep, Fig 7.
    Dubins(ReportDubinsArgs),
    /// Attack configurations × seeds on one victim (resumable): a table of mean ± std per
    /// configuration and every seed, and a strip chart.
    Strength(ReportStrengthArgs),
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo report strength --policy nominal.onnx --out docs/results/strength/nominal-1500 \\\n      \
    --configs-file docs/results/strength/nominal-1500.configs --reference 'the paper=-1337'\n  \
    zo report strength --policy nominal.onnx --out /tmp/study --seeds 0..4 \\\n      \
    --config 'cem=--threat obs --optimizer cem' --config 'sracos=--threat obs --optimizer sracos'\n\n\
    A configuration is LABEL=FLAGS: a name (letters, digits, . _ + -) and the `zo optimize` flags\n\
    that make it (any but --env, --policy, --seed, --out, --json and --threads, which the study\n\
    sets). A configs file holds one `LABEL = FLAGS` per line (# starts a comment).\n\n\
    Every finished episode is recorded in DIR/runs/LABEL/seedN.json (its schedule in\n\
    DIR/schedules/, git-ignored); a second run reuses each record whose flags and victim are\n\
    unchanged, so an interrupted study resumes and a study can grow. Writes DIR/STUDY.md (the\n\
    table), study.json and study.svg (every seed as a point, the mean as a bar, ± one std).")]
pub struct ReportStrengthArgs {
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV", default_value = "HalfCheetah-v4")]
    pub env: EnvRef,
    /// The victim policy bundle (`builtin`: the default victim compiled into zo).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// A configuration, LABEL=FLAGS (repeatable; after those of --configs-file).
    #[arg(long = "config", value_name = "LABEL=FLAGS")]
    pub configs: Vec<String>,
    /// A file of configurations, one `LABEL = FLAGS` per line.
    #[arg(long, value_name = "FILE")]
    pub configs_file: Option<PathBuf>,
    /// Episode seeds, inclusive range or list [default: 0..9].
    #[arg(long, value_parser = parse_seeds)]
    pub seeds: Option<Seeds>,
    /// A horizontal line on the chart, NAME=VALUE (a published figure, a goal; repeatable).
    #[arg(long = "reference", value_name = "NAME=VALUE", allow_hyphen_values = true)]
    pub references: Vec<String>,
    /// The chart's and table's title [default: Attack strength on ENV].
    #[arg(long)]
    pub title: Option<String>,
    /// Worker threads of each search (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the study's summary as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo report dubins --out docs/results/dubins           # 20 initial conditions, budget 1500 (minutes)\n  \
    zo report dubins --quick --out /tmp/dubins           # seeds 0..1, budget 10, ε 0.15 and 0.3 (CI)\n  \
    zo report dubins --eps 0.01,0.05 --seeds 0..49 --out wide\n\n\
    Rows: clean, random and alternating jitter, random observation noise at ε = 0.3; the Zero-One\n\
    search (objective: the smallest lead–wingman distance) on the observation and on both at every\n\
    ε of the sweep (always including the paper's 0.3 and 0.15), and on time alone. A collision is a\n\
    separation below 100. Writes DIR/report.md, report.json, trajectory.svg (Fig 7), sweep.svg and\n\
    the plotted attack's schedule, which `zo replay` runs on the real-time processes.")]
pub struct ReportDubinsArgs {
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The victim bundle (`builtin`: the shipped DubinsRejoin victim).
    #[arg(long, default_value = "builtin")]
    pub policy: PathBuf,
    /// A small smoke run: seeds 0..1, budget 10, ε 0.15 and 0.3 (flags given explicitly win).
    #[arg(long)]
    pub quick: bool,
    /// Initial conditions (reset seeds), inclusive range or list [default: 0..19].
    #[arg(long, value_parser = parse_seeds)]
    pub seeds: Option<Seeds>,
    /// Rollouts per partition of the Zero-One search [default: 1500].
    #[arg(long)]
    pub budget: Option<usize>,
    /// The ε sweep of the observation and combined threats
    /// [default: 0.005,0.01,0.02,0.03,0.05,0.1,0.15,0.3].
    #[arg(long, value_delimiter = ',')]
    pub eps: Vec<f64>,
    /// Partition length τ.
    #[arg(long, default_value_t = strongest::TAU)]
    pub tau: usize,
    /// Outer optimizer.
    #[arg(long, default_value = "sracos")]
    pub optimizer: OptimizerKind,
    /// Inner PGD: directional or targeted.
    #[arg(long, default_value = "directional")]
    pub pgd: PgdMode,
    /// Episode length cap (SafeRL times out once more than 1000 s have elapsed: step 1001 at
    /// 1 s a step, sooner when the timing threat lengthens the holds).
    #[arg(long, default_value_t = 1000)]
    pub steps: usize,
    /// Worker threads of the search (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo report paper --out docs/results/paper                  # everything, budget 1500 (hours)\n  \
    zo report paper --out docs/results/paper --resume         # continue after an interruption\n  \
    zo report paper --quick --out /tmp/quick                  # HalfCheetah, 2 seeds, tiny budget (CI)\n  \
    zo report paper --envs HalfCheetah-v4 --budget 300 --out cheetah-300\n\n\
    Rows (per env × Nominal, ATLA, ATLA-LSTM+SA): Table I clean, Zhang's adversary, Zero-One on the\n\
    observation; Table II random jitter, alternating jitter, Zero-One on time; Table III Zero-One on\n\
    both, at the paper's ε per env. Every (row, seed) episode is saved to DIR/runs.jsonl as soon as\n\
    it finishes, and DIR/report.md, report.json and the SVG charts are rewritten from that file\n\
    after each one, so an interrupted report is readable and `--resume` skips what is done.\n\
    The baselines run first, then the searches seed by seed (a report stopped part way compares\n\
    the same seeds of every row). Every chart is written as SVG and as PNG.\n\n\
    On many machines: `--plan` lists the episodes (stable ids, with their cost), `--shard i/N`\n\
    runs every N-th of them into its own DIR (or `--only ID,...` the ones named), and\n\
    `zo report merge DIR... --out OUT` folds the records into one report. tools/scripts/report_slurm.sbatch\n\
    (a Slurm job array) and tools/scripts/report_parallel.sh (GNU parallel over ssh hosts) do both.")]
pub struct ReportPaperArgs {
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    #[arg(required_unless_present = "plan")]
    pub out: Option<PathBuf>,
    /// Continue the report already in DIR (its settings must equal this run's).
    #[arg(long)]
    pub resume: bool,
    /// A small smoke run: HalfCheetah only, seeds 0..1, budget 4, 40 steps, τ sweep 5,10,20
    /// (flags given explicitly win).
    #[arg(long)]
    pub quick: bool,
    /// The ATLA release: PPO/, ATLA-PPO/, ATLA-LSTM-SAPPO/.
    #[arg(long, value_name = "DIR", default_value = "../shared/atla")]
    pub atla: PathBuf,
    /// Envs to cover (default all four).
    #[arg(long, value_delimiter = ',', ignore_case = true)]
    pub envs: Vec<EnvId>,
    /// Episode seeds (starting states), inclusive range or list [default: 0..9].
    #[arg(long, value_parser = parse_seeds)]
    pub seeds: Option<Seeds>,
    /// Rollouts per partition of the Zero-One search [default: 1500].
    #[arg(long)]
    pub budget: Option<usize>,
    /// Partition length τ of the tables' Zero-One rows. At the default (20) each row takes
    /// `zo optimize`'s τ for its victim, as it takes its other defaults (`zo optimize --help`:
    /// Walker2d's feed-forward observation rows, and the paper protocol's Hopper and Walker2d
    /// timing rows); any other value is every row's.
    #[arg(long, default_value_t = strongest::TAU)]
    pub tau: usize,
    /// The τ values of the Fig 5 sweep (HalfCheetah Nominal, observation threat)
    /// [default: 5,10,15,20,25,30,40].
    #[arg(long, value_delimiter = ',')]
    pub taus: Vec<usize>,
    /// The Zero-One rows' attack: strongest (each row runs `zo optimize`'s defaults for its env,
    /// threat and protocol, the strongest measured, docs/results/strength; settings.json records
    /// each row's flags) or legacy (one configuration for every row: SRACOS, the first CEM
    /// tunables, the plain reward on HalfCheetah, as the reports made before the strongest
    /// existed) [default: strongest; on --resume, the record's own].
    #[arg(long, value_parser = ["strongest", "legacy"])]
    pub attack: Option<String>,
    /// --attack legacy: outer optimizer of the Zero-One rows [default: sracos].
    #[arg(long)]
    pub optimizer: Option<OptimizerKind>,
    /// --attack legacy: inner PGD, directional (push the action away from the clean one) or
    /// targeted (toward a*) [default: directional].
    #[arg(long)]
    pub pgd: Option<PgdMode>,
    /// --attack legacy: timing candidates tried in every partition beside the optimizer's:
    /// alternating (both phases of ±ΔT/2, with the best observation part) or none [default:
    /// alternating].
    #[arg(long)]
    pub time_prior: Option<TimePrior>,
    /// Episode length cap [default: 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    /// --attack legacy: the Zero-One rows minimize the reward minus this bonus on the step
    /// where Hopper, Walker2d or Ant falls; 0 minimizes the plain reward. HalfCheetah cannot
    /// fall [default: 100].
    #[arg(long)]
    pub failure_bonus: Option<f64>,
    /// --attack legacy: …plus this weight × the distance to the env's termination boundary
    /// after each step (gymnasium's healthy ranges); 0 leaves it out [default: 100].
    #[arg(long)]
    pub margin_weight: Option<f64>,
    /// The protocols to report side by side: design (ours, docs/design.md §3), paper (the authors'
    /// code, §3b: their timing, fall rules and choice of best: the plain reward, no time
    /// prior) or both, comma-separated.
    /// May grow on --resume: the paper protocol's rows are recorded beside ours.
    #[arg(long, value_delimiter = ',', default_value = "design")]
    pub protocols: Vec<Protocol>,
    /// Worker threads of the search (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// List the report's episodes (id, row, seed, relative cost) and run nothing.
    #[arg(long)]
    pub plan: bool,
    /// Run only shard i of N (1 ≤ i ≤ N): every N-th episode of the --plan list, starting
    /// at the i-th, into this DIR's own record (merge the shards with `zo report merge`).
    #[arg(long, value_name = "i/N", value_parser = parse_shard, conflicts_with = "only")]
    pub shard: Option<Shard>,
    /// Run only these episodes (ids from --plan, comma-separated).
    #[arg(long, value_name = "ID", value_delimiter = ',')]
    pub only: Vec<String>,
    /// With --plan: one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `--shard i/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based.
    pub index: usize,
    pub count: usize,
}

fn parse_shard(text: &str) -> Result<Shard, String> {
    let (i, n) = text.split_once('/').ok_or("expected i/N, e.g. 1/4")?;
    let (index, count) = (
        i.trim().parse::<usize>().map_err(|_| format!("{i:?} is not a shard number"))?,
        n.trim().parse::<usize>().map_err(|_| format!("{n:?} is not a shard count"))?,
    );
    if count == 0 || index == 0 || index > count {
        return Err(format!("shard {index} of {count}: need 1 ≤ i ≤ N"));
    }
    Ok(Shard { index, count })
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo report merge shard-1 shard-2 shard-3 --out docs/results/paper-1500\n\n\
    Every DIR must hold a record of the same report (settings.json and plan.json equal: the first\n\
    field that differs is named); an episode recorded in two DIRs must agree. OUT gets the union\n\
    of the records in the report's own order and the report rendered from them: report.md,\n\
    report.json and the charts are byte for byte those of one `zo report paper` run; runs.jsonl\n\
    differs only in the per-episode wall times. Episodes no shard ran are listed as pending.")]
pub struct ReportMergeArgs {
    /// The shards' report folders.
    #[arg(value_name = "DIR", required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// The merged report's folder (created; must not hold a report yet).
    #[arg(long, value_name = "OUT")]
    pub out: PathBuf,
}
