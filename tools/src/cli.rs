//! The `zo` command line: every flag and what it means.

use std::path::PathBuf;

use crate::strongest;
use adversary::optim::{CemSettings, CmaSettings, OptimizerKind, Tuning};
use adversary::pgd::{PgdMode, PgdStart};
use adversary::search::{SearchKind, TimePrior, WarmStart};
use clap::{Args, Parser, Subcommand};
use plant_sim::{EnvId, EnvRef};
use schedules::ipc::{EngineKind, ReplayMode, WaitKind};
use schedules::protocol::Protocol;
use schedules::schedule::{Actuation, Threat};
use schedules::timing::Integration;

/// The help text of every `--protocol` flag.
pub const PROTOCOL_HELP: &str = "Evaluation protocol: design (ours, docs/design.md §3: the env's own control \
    period and integrator step, gymnasium's termination) or paper (the authors' code, docs/design.md §3b, to \
    compare with their tables: timing attacks run every env with a 0.01 s integrator step and return \
    to the grid at each τ-step partition's end, jitter baselines never stop at a fall, the search \
    stops candidates at the authors' is_done and keeps its best as their cost function did, δ covers \
    the network's whole input, e.g. Ant's 111). Recorded in schedules; a schedule replays only under \
    its own protocol";

#[derive(Debug, Parser)]
#[command(
    name = "zo",
    version,
    about = "Zero-One testbed: attack neural-network controllers in time and state",
    long_about = "Zero-One testbed: attack neural-network controllers in time and state.\n\n\
        Plants are gymnasium 1.4's MuJoCo benchmarks (HalfCheetah-v4, Hopper-v4, Walker2d-v4, \
        Ant-v4) on libmujoco 3.17.0 and SafeRL's 2-D Dubins rejoin task (DubinsRejoin, native), \
        with actuation instants t_i = i·ΔT + γ_i.\n\n\
        Two evaluation protocols (--protocol). design, the default everywhere, is our timing \
        model (docs/design.md §3): γ_i ∈ [−ΔT/2, ΔT/2] shifts the actuation instant inside the env's own \
        control period, a held duration is integrated with the model's own step, and an episode \
        ends where gymnasium's termination rule fires. It is the physically consistent one.\n\n\
        paper reproduces the authors' code (docs/design.md §3b) so their tables compare like for like: a \
        timing attack runs every env with a 0.01 s integrator step (Hopper and Walker2d: 5× their \
        own, each step lasting 0.04 s instead of 0.008 s, which alone makes the robot fall within \
        ~10 steps) and returns to the grid at each τ-step partition's end; the jitter baselines \
        never stop at a fall (so a fallen Hopper still collects ~1000); the Zero-One search stops \
        candidates at the authors' is_done and keeps its best as their cost function did; δ covers \
        each network's whole input (Ant: 111). Their Hopper and Walker2d rows of Tables II–III \
        (rewards 4–8 and −46–1 for Zero-One) are this protocol's falls, not the attack's.\n\n\
        Exit codes: 0 success, 1 runtime failure, 2 bad input (nothing is run or written)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one episode of a plant from a seed or a given state with given actions.
    Rollout(RolloutArgs),
    /// Convert an ATLA release checkpoint (a victim or Zhang's adversary) into a policy bundle.
    ImportAtla(ImportAtlaArgs),
    /// Convert a Stable-Baselines3 model (PPO, A2C, SAC, TD3 with MlpPolicy) into a policy bundle.
    ImportSb3(ImportSb3Args),
    /// Evaluate a policy bundle over seeds, clean, under a baseline attack, or replaying a schedule.
    Eval(EvalArgs),
    /// Search an attack schedule with the Zero-One attack (outer zeroth-order search, inner PGD).
    Optimize(OptimizeArgs),
    /// Train a victim policy with Augmented Random Search on the plant (writes a bundle).
    Train(TrainArgs),
    /// Replay a schedule in real time on the three processes (plant_sim, controller, adversary).
    Replay(ReplayArgs),
    /// Run a victim in real time on the three processes, clean or under a baseline attack.
    Live(LiveArgs),
    /// Turn what a killed run left (`RUN.mcap.part`) into an indexed recording Foxglove opens.
    Recover(RecoverArgs),
    /// Compare wait strategies side by side: how precisely this machine realizes periodic
    /// instants (wake lateness), with cyclictest as the reference.
    Timing(TimingArgs),
    /// Sweep a threat's strength on a victim and plot what it costs.
    #[command(subcommand)]
    Study(StudyCommand),
    /// Measure performance and print figures (nothing here is a pass/fail test).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run a whole evaluation and write it up as a report (Markdown, JSON, SVG charts).
    #[command(subcommand)]
    Report(ReportCommand),
}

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
    `zo report merge DIR... --out OUT` folds the records into one report. tools/report_slurm.sbatch\n\
    (a Slurm job array) and tools/report_parallel.sh (GNU parallel over ssh hosts) do both.")]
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
    /// Partition length τ of the tables' Zero-One rows.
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

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo import-atla ../shared/atla/PPO/model-ppo-halfcheetah.model --env HalfCheetah-v4 --out cheetah.onnx\n  \
    zo import-atla ../shared/atla/PPO/attack-ppo-halfcheetah.model --env HalfCheetah-v4 --out cheetah-zhang.onnx\n\n\
    Files named attack-* import Zhang's adversary (its output m(z) is applied as z + ε·tanh(m(z)));\n\
    others import the victim. torch is not needed: both torch.save formats are read natively.")]
pub struct ImportAtlaArgs {
    /// The `.model` checkpoint from the ATLA release.
    #[arg(value_name = "CHECKPOINT")]
    pub checkpoint: PathBuf,
    /// The plant the policy was trained on.
    #[arg(long, ignore_case = true)]
    pub env: EnvId,
    /// Where to write the ONNX bundle (written atomically).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub out: PathBuf,
    /// Import the victim or the adversary regardless of the file name.
    #[arg(long, value_parser = ["victim", "adversary"])]
    pub role: Option<String>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
    zo recover run.mcap.part             # writes run.mcap\n  \
    zo recover run.mcap.part saved.mcap\n\n\
    A run stopped by Ctrl-C, SIGTERM or SIGHUP finishes its file itself. One killed outright\n\
    (SIGKILL, the OOM killer, a power cut) leaves RUN.mcap.part: every chunk closed before the\n\
    kill (they close at least every 100 ms), perhaps half a chunk, and no summary, which\n\
    Foxglove and the indexed readers need. This keeps every message of every complete chunk\n\
    (a torn one is dropped whole), the metadata and attachments, with the same channel ids,\n\
    sequence numbers and times, and writes them with a summary and indexes. The .part file is\n\
    left as it was. Exit 2: not an MCAP file, nothing complete in it, or OUT exists.")]
pub struct RecoverArgs {
    /// The unfinished recording.
    #[arg(value_name = "PART")]
    pub part: PathBuf,
    /// Where to write the recording [default: PART without its `.part`].
    #[arg(value_name = "OUT")]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
    zo import-sb3 ppo_hopper.zip --env Hopper-v4 --out hopper-ppo.onnx\n  \
    zo import-sb3 ppo_hopper.zip --vecnormalize vecnormalize.pkl --env Hopper-v4 --out hopper-ppo.onnx\n\n\
    The bundle computes SB3's model.predict(obs, deterministic=True): PPO and A2C the Gaussian's\n\
    mean clipped to the action bounds, SAC the tanh-squashed mean and TD3 its actor, both mapped\n\
    onto the bounds. torch and SB3 are not needed: the zip's policy.pth, its data JSON and the\n\
    VecNormalize pickle are read natively, without importing anything they name.")]
pub struct ImportSb3Args {
    /// The zip that SB3's `model.save` wrote.
    #[arg(value_name = "MODEL.zip")]
    pub model: PathBuf,
    /// The plant the policy was trained on (its observation width and action bounds must match).
    #[arg(long, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The `VecNormalize.save` pickle the model was trained under: its observation mean and
    /// variance become the bundle's normalizer (reward normalization does not affect actions).
    #[arg(long, value_name = "vecnormalize.pkl")]
    pub vecnormalize: Option<PathBuf>,
    /// Where to write the ONNX bundle (written atomically).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub out: PathBuf,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

/// `--env`'s long help: every plant a name reaches (a test holds it to the shipped list).
pub const ENV_HELP: &str = "Plant: a built-in (HalfCheetah-v4, Hopper-v4, Walker2d-v4, Ant-v4, DubinsRejoin); \
a shipped spec: Ant-v5, HalfCheetah-v5, Hopper-v5, Walker2d-v5, Humanoid-v4, Humanoid-v5, HumanoidStandup-v4, \
HumanoidStandup-v5, InvertedPendulum-v4, InvertedPendulum-v5, InvertedDoublePendulum-v4, InvertedDoublePendulum-v5, \
Pusher-v5, Reacher-v4, Reacher-v5, Swimmer-v4, Swimmer-v5, or the built-ins written as specs (Ant-v4-spec, \
HalfCheetah-v4-spec, Hopper-v4-spec, Walker2d-v4-spec); or a spec file, my_robot.toml (docs/spec-files.md).";

/// `--env`: a built-in plant, a shipped spec by name, or a spec file (loaded and checked
/// here, so a bad spec is a usage error naming its field).
pub fn parse_env(text: &str) -> Result<EnvRef, String> {
    EnvRef::parse(text).map_err(|e| e.to_string())
}

/// A list of episode seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Seeds(pub Vec<u64>);

fn parse_seeds(s: &str) -> Result<Seeds, String> {
    let bad = || format!("'{s}' is not a seed list: use A..B (inclusive), A,B,C or a single seed");
    if let Some((a, b)) = s.split_once("..") {
        let (a, b): (u64, u64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
        if a > b {
            return Err(format!("seed range {a}..{b} is empty (A..B is inclusive, A ≤ B)"));
        }
        return Ok(Seeds((a..=b).collect()));
    }
    s.split(',').map(|p| p.trim().parse().map_err(|_| bad())).collect::<Result<_, _>>().map(Seeds)
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx --attack zhang:cheetah-zhang.onnx --eps 0.15 --json\n  \
    zo eval --env Hopper-v4 --policy hopper.onnx --attack random-obs --seeds 0..99\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx --attack alternating-jitter\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx --attack schedule:attack.json --json\n  \
    zo timing --wait sleep --fifo off --hdr-log idle.hlog && \\\n      \
    zo eval --env HalfCheetah-v4 --policy builtin --attack measured-jitter:idle.hlog --measured-scale 10\n\n\
    measured-jitter:FILE takes a zo timing --hdr-log interval log, a cyclictest -h histogram,\n\
    a recording (.mcap: its measured actuation errors) or a plain trace (first line lateness_us,\n\
    then one value per line): each lateness L becomes γ = k·L (k: --measured-scale), values past\n\
    ±ΔT/2 set to the edge and counted (docs/timing.md).\n\n\
    ε is in normalized-observation (z) units; its default is the paper's for the env\n\
    (HalfCheetah 0.15, Hopper 0.075, Walker2d 0.05, Ant 0.15).\n\n\
    A schedule (from `zo optimize`) carries its own start state: --attack schedule:FILE runs that\n\
    one episode (--seeds and --steps do not apply) and its mean is the episode's total reward,\n\
    equal bit for bit to the total_reward `zo optimize` printed.")]
pub struct EvalArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim policy bundle (`builtin`: the default victim compiled into zo: HalfCheetah, Hopper and DubinsRejoin).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// Seeds, inclusive range or list (10 starting states = 0..9).
    #[arg(long, default_value = "0..9", value_parser = parse_seeds)]
    pub seeds: Seeds,
    /// none, random-obs (δ uniform in the ε-ball), zhang:ADVERSARY.onnx, random-jitter
    /// (γ_i uniform in ±ΔT/2), alternating-jitter (γ_i = ∓ΔT/2), measured-jitter:FILE (γ from
    /// a machine's measured lateness) or schedule:SCHEDULE.json.
    #[arg(long, default_value = "none")]
    pub attack: String,
    /// Attack budget ‖δ‖∞ ≤ ε in z units (default: the paper's ε for the env).
    #[arg(long, allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// Episode length cap [default: the plant's episode length: its spec's time_limit, as
    /// gymnasium's max_episode_steps (Reacher 50, Pusher 100), else 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    #[arg(long, default_value = "design", help = PROTOCOL_HELP)]
    pub protocol: Protocol,
    #[command(flatten)]
    pub measured: MeasuredFlags,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo rollout --env HalfCheetah-v4 --seed 0 --random-actions 1 --steps 1000\n  \
    zo rollout --env Hopper-v4 --init init.json --actions actions.json --gamma gamma.json --json\n  \
    zo rollout --env Walker2d-v4 --seed 3 --random-actions 0 --gamma alternating\n\n\
    File formats:\n  \
    INIT.json     {\"qpos\": [..nq..], \"qvel\": [..nv..]}\n  \
    ACTIONS.json  [[..act_dim..], ...]   one action per step, inside the actuators' control range\n  \
    GAMMA.json    [0.0, γ_1, ..., γ_N]   seconds; γ_0 = 0 and |γ_i| ≤ ΔT/2. N entries are also\n                accepted (then γ_N = 0: the episode ends on the grid).")]
pub struct RolloutArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// Start from the benchmark's reset distribution drawn with this seed.
    #[arg(long, conflicts_with = "init", required_unless_present = "init")]
    pub seed: Option<u64>,
    /// Start from the joint state in this file.
    #[arg(long, value_name = "INIT.json")]
    pub init: Option<PathBuf>,
    /// Actions to apply, one per step.
    #[arg(
        long,
        value_name = "ACTIONS.json",
        conflicts_with_all = ["random_actions", "policy"],
        required_unless_present_any = ["random_actions", "policy"]
    )]
    pub actions: Option<PathBuf>,
    /// Instead of actions: a victim policy bundle closing the loop (`builtin`: the default victim).
    #[arg(long, value_name = "BUNDLE.onnx", conflicts_with = "random_actions")]
    pub policy: Option<PathBuf>,
    /// Instead of a file: uniformly random actions in the control range from this seed.
    #[arg(long, value_name = "SEED")]
    pub random_actions: Option<u64>,
    /// Actuation offsets γ: a GAMMA.json file, `alternating` (±ΔT/2), `random:SEED`, or
    /// `measured:FILE` (a measured lateness record, drawn from --seed or 0; see zo eval --help).
    /// Default: none (γ ≡ 0, the benchmark).
    #[arg(long, value_name = "GAMMA")]
    pub gamma: Option<String>,
    #[command(flatten)]
    pub measured: MeasuredFlags,
    /// How a held duration is integrated: `exact` (model steps, then one shorter step) or
    /// `scaled` (all frame_skip substeps of d/frame_skip, as the paper's code did)
    /// [default: exact; scaled under --protocol paper].
    #[arg(long)]
    pub timing: Option<Integration>,
    /// With --protocol paper and --gamma, offsets live in the authors' period (each step's
    /// integrator step is 0.01 s + γ_{i+1}/frame_skip − γ_i/frame_skip) and the episode never
    /// stops at a fall, as their jitter runs; `alternating` and `random:SEED` return to the
    /// grid every 20 instants.
    #[arg(long, default_value = "design", help = PROTOCOL_HELP)]
    pub protocol: Protocol,
    /// Steps to run (at most; the episode stops at termination). Default: the number of
    /// actions, or the plant's episode length with --random-actions or --policy (its spec's time_limit, else 1000).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo optimize --env HalfCheetah-v4 --policy controller/victims/halfcheetah.onnx --threat obs --out attack.json\n  \
    zo optimize --env HalfCheetah-v4 --policy nominal.onnx --threat obs+time --eps 0.15 --tau 20 --budget 1500 \\\n      \
    --optimizer sracos --pgd directional --seed 3 --out seed3.json --json\n  \
    zo eval --env HalfCheetah-v4 --policy nominal.onnx --attack schedule:seed3.json   # replays it exactly\n\n\
    How it works: the episode is cut into partitions of --tau steps. For each, the outer optimizer\n\
    proposes targets a* (obs threat) and/or actuation offsets γ (time threat) for the τ steps,\n\
    --budget rollouts are run from the partition's start (each step running PGD toward a*_i within\n\
    ‖δ‖∞ ≤ ε in normalized-observation units), and the lowest-cost proposal is committed.\n\n\
    Search dimension per partition: τ·act_dim (obs), τ (time), τ·(act_dim + 1) (obs+time);\n\
    with --search state, τ·obs_dim instead of τ·act_dim (δ searched directly, no PGD).\n\
    The schedule written to --out is validated and written atomically; the same --seed gives the\n\
    same schedule, bit for bit, for any --threads.")]
pub struct OptimizeArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim policy bundle (`builtin`: the default victim compiled into zo: HalfCheetah, Hopper and DubinsRejoin).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// Everything that decides which attack it is (the flags `zo report strength`
    /// configurations are written in).
    #[command(flatten)]
    pub flags: SearchFlags,
    /// Episode seed (initial state); also seeds the optimizer.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where to write the schedule (JSON, zo-schedule/1).
    #[arg(long, value_name = "SCHEDULE.json")]
    pub out: PathBuf,
    /// Print one JSON object instead of a summary (and no progress bar).
    #[arg(long)]
    pub json: bool,
}

/// The settings of one Zero-One search, apart from the plant, the victim, the seed and the
/// machine: `zo optimize`'s flags, and the syntax of a `zo report strength` configuration.
#[derive(Debug, Clone, Args)]
pub struct SearchFlags {
    /// What the attacker controls: obs (δ on observations), time (actuation offsets γ) or
    /// obs+time (required for a Zero-One search).
    #[arg(long)]
    pub threat: Option<Threat>,
    /// Observation budget ‖δ‖∞ ≤ ε in z units (default: the paper's ε for the env).
    #[arg(long, allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// Partition length τ in steps (the paper: 20 for HalfCheetah).
    #[arg(long, default_value_t = strongest::TAU)]
    pub tau: usize,
    /// Rollouts per partition (the paper's strength runs: 1500).
    #[arg(long, default_value_t = strongest::BUDGET)]
    pub budget: usize,
    /// Outer optimizer: sracos (ZOOpt's sequential RACOS), cem (cross-entropy, --cem-*),
    /// cma-es (separable CMA-ES, --cma-*) or random [default: the strongest measured for the
    /// threat (docs/results/strength, HalfCheetah Nominal, budget 1500, plain reward, seeds
    /// 0..4): cem for obs (−1833, against cma-es −1316) and obs+time, sracos for time].
    #[arg(long)]
    pub optimizer: Option<OptimizerKind>,
    /// Proposals per optimizer round for sracos and random (part of the algorithm, not of the
    /// machine: results depend on it, not on --threads; 1 is ZOOpt's sequential SRACOS)
    /// [default: 1 for the time threat (−419 ± 225 against 2's −346 ± 142, HalfCheetah
    /// Nominal, budget 1500, seeds 0..9), 2 elsewhere, so both cores evaluate].
    #[arg(long)]
    pub batch: Option<usize>,
    #[command(flatten)]
    pub tuning: TuningArgs,
    /// Where each partition's CEM or CMA-ES search starts: none (the box's centre) or previous
    /// (the previous partition's best point; measured weaker: −1378 against −1833)
    /// [default: none].
    #[arg(long)]
    pub warm_start: Option<WarmStart>,
    /// Clean-policy steps a candidate must survive past its partition without flipping (the
    /// paper authors' `is_done`) before it may be kept as the best; 0: no look-ahead
    /// [default: τ on HalfCheetah (a flip the partition cannot see yet still costs the rest
    /// of the episode: −2550 against −2414 over seeds 0..4), 0 elsewhere and under --protocol
    /// paper, which has its own].
    #[arg(long)]
    pub lookahead: Option<usize>,
    /// Clean-policy steps run past each candidate's partition, their reward added to its
    /// cost until the plant's stop rule: a candidate that leaves the victim falling within
    /// them is scored with the fall, which the partition alone cannot see; 0: none
    /// [default: τ for a recurrent victim under Hopper's and Walker2d's observation threat
    /// (the ATLA-LSTM networks, seeds 0..9: Hopper 2294 → 1409 with it, Zhang's learned
    /// adversary 2038; Walker2d 1566 → 1006, the paper 1246), else 0; not under --protocol
    /// paper; docs/results/strength/LEDGER.md, "Continuation"].
    #[arg(long)]
    pub continuation: Option<usize>,
    /// PGD loss: directional (push actions to sign(a*)'s rails: the strongest measured, about
    /// 15× targeted's damage, and −1833 against ce's −1262 with the default CEM), targeted
    /// (‖π(z+δ) − a*‖²) or ce (the paper code's AdverTorch cross-entropy loss, docs/design.md §3b)
    /// [default: directional].
    #[arg(long)]
    pub pgd: Option<PgdMode>,
    /// PGD iterations per step (the paper's code: 2 of step ε; the authors measured 1 as
    /// strong as 2, −1557 against −1564) [default: 2].
    #[arg(long)]
    pub pgd_iters: Option<u32>,
    /// PGD step in z units (default: ε, as the paper's code).
    #[arg(long, allow_negative_numbers = true)]
    pub pgd_step: Option<f64>,
    /// PGD start: zero (deterministic; the authors measured it stronger than random) or
    /// random (uniform in the ε-ball, seeded) [default: zero].
    #[arg(long)]
    pub pgd_start: Option<PgdStart>,
    /// Timing candidates tried in every partition beside the optimizer's (threats time and
    /// obs+time): alternating (both phases of ±ΔT/2, two extra rollouts per partition, kept
    /// when better) or none (the optimizer alone) [default: alternating (Hopper's time attack:
    /// 719 with it, 1538 without, budget 200), but none for HalfCheetah's time threat (−244
    /// without it, +336 with it: the pattern wins partitions and loses the episode) and under
    /// --protocol paper].
    #[arg(long)]
    pub time_prior: Option<TimePrior>,
    /// Threats time and obs+time: the window the offsets may use, as a fraction s ∈ (0, 1] of
    /// ±ΔT/2 (γ within ±s·ΔT/2): the worst case at a smaller jitter amplitude, as
    /// `zo study jitter --measured` compares a machine's measured jitter with [default: 1].
    #[arg(long)]
    pub time_amplitude: Option<f64>,
    /// zero-one (targets a* + PGD) or state (δ searched directly: the paper's State Optimization).
    #[arg(long, default_value = "zero-one")]
    pub search: SearchKind,
    /// Cost to minimize: reward; reward+failure (minus --failure-bonus on termination);
    /// reward+failure+margin (also plus --margin-weight × the distance to the env's
    /// termination boundary after each step, which steers toward falls a partition cannot reach);
    /// min-separation (the smallest lead–wingman distance: DubinsRejoin's collision falsification);
    /// reward+velocity (plus --velocity-weight × the forward velocity the partition ends with,
    /// so the search stops being myopic about where it leaves the victim); reward+upright
    /// (HalfCheetah: plus --upright-penalty for every step spent flipped, pitch ≤ −0.8 rad);
    /// reward+upright+velocity (both); auto (each of the env's candidates, its fixed objective
    /// and the plain reward, runs a whole episode at budget min(--budget, 200) with this seed;
    /// each whose screen paid at most 50% more than the best one's is searched again at the
    /// full budget, and the episode that paid least of all is kept: the best objective depends
    /// on the network, not only the env; the screen is recorded in the schedule).
    /// [default: the strongest measured per env (docs/results/strength): auto for the
    /// observation threat on Hopper and Walker2d (Hopper ATLA: the plain reward 831 against
    /// the fall objective's 1471, Hopper Nominal 83 against 3248 the other way round); Ant
    /// reward+failure+margin for every threat (the screen at budget 200 misjudged it: ATLA
    /// seed 1, 253 against auto's 999);
    /// HalfCheetah reward+upright+velocity for obs and obs+time (the plain reward flips the
    /// cheetah, which then pays only its control cost: −2550 against −1833 at budget 1500,
    /// seeds 0..4) and the plain reward for its time threat (−315 against −11); Hopper and
    /// Walker2d reward+failure+margin for time and obs+time; DubinsRejoin min-separation; reward
    /// under --protocol paper]
    #[arg(long, value_parser = ["reward", "reward+upright", "reward+velocity", "reward+upright+velocity", "reward+failure", "reward+failure+margin", "min-separation", "auto"])]
    pub objective: Option<String>,
    /// `--objective auto`: independent searches of each candidate's screen episode (the
    /// lowest kept). The greedy search is not monotone in its draws or its budget, so a few
    /// cheap searches can beat one long one; each restart costs one screen episode.
    #[arg(long, default_value_t = adversary::screen::SCREEN_RESTARTS, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub screen_restarts: u32,
    /// Cost of each step the cheetah spends flipped (the objectives with upright).
    #[arg(long, default_value_t = strongest::UPRIGHT_PENALTY, allow_negative_numbers = true)]
    pub upright_penalty: f64,
    /// Steps the end velocity is assumed to last (the objectives with velocity).
    #[arg(long, default_value_t = strongest::VELOCITY_WEIGHT, allow_negative_numbers = true)]
    pub velocity_weight: f64,
    /// Bonus subtracted from the cost when the plant terminates (reward+failure only).
    #[arg(long, default_value_t = strongest::FAILURE_BONUS, allow_negative_numbers = true)]
    pub failure_bonus: f64,
    /// Weight of the distance to the termination boundary (reward+failure+margin only).
    #[arg(long, default_value_t = strongest::MARGIN_WEIGHT)]
    pub margin_weight: f64,
    /// Episode length cap [default: the plant's episode length: its spec's time_limit, as
    /// gymnasium's max_episode_steps (Reacher 50, Pusher 100), else 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    /// How held durations are integrated: exact or scaled (see `zo rollout --help`)
    /// [default: exact; scaled under --protocol paper for the threats that shift time, which
    /// it requires there].
    #[arg(long)]
    pub timing: Option<Integration>,
    /// Under paper, --time-prior, --objective and --failure-bonus do not apply (the
    /// authors' cost function decides) and --pgd ce is their exact inner loss.
    #[arg(long, default_value = "design", help = PROTOCOL_HELP)]
    pub protocol: Protocol,
    /// Robust scoring for schedules meant for replay on a real loop: each candidate's cost is
    /// the mean over its nominal rollout and N shadow replays of the schedule so far, each
    /// starting a few ulps away and landing every action after a latency drawn from
    /// --robust-latency (common random numbers: the same draws for every candidate, so a run
    /// is bit-identical for its seed). Each candidate costs N + 1 rollouts; 0: the nominal
    /// rollout alone, the strongest offline [default: 0. Measured with 4 (HalfCheetah obs,
    /// seed 0, faithful replays at speed 1; docs/realtime-online.md): closed-loop shadows took
    /// closed-loop replay on Nominal from 54% to 65% of the damage (within the runs' spread),
    /// open-loop replay and the defended ATLA network did not gain, and the offline damage
    /// fell 20–62% at ~5× the search time. For a real loop, `zo replay --mode online`].
    #[arg(long, value_name = "N")]
    pub robust_draws: Option<usize>,
    /// The actuation latency the shadows draw from: the `actuation_error_us` percentiles of a
    /// `zo replay --json` or `zo live --json` summary from the loop the schedule is meant for
    /// [default: this VM's faithful loop at 20 Hz, p50 129 µs, p99 603 µs].
    #[arg(long, value_name = "SUMMARY.json")]
    pub robust_latency: Option<PathBuf>,
    /// How the shadows replay a candidate: open-loop (the nominal rollout's δ, as `zo replay
    /// --mode open-loop`) or closed-loop (PGD toward its targets on their own states, as
    /// `--mode closed-loop`; PGD's cost per shadow) [default: open-loop].
    #[arg(long, value_name = "MODE")]
    pub robust_replay: Option<schedules::ipc::ReplayMode>,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo replay --schedule attack.json --policy builtin --speed 0          # lockstep, as fast as possible\n  \
    zo replay --schedule attack.json --policy nominal.onnx --speed 1 --actuation faithful --json\n  \
    zo replay --schedule attack.json --policy nominal.onnx --mode online --actuation faithful --save-schedule applied.json\n\n\
    Three processes talk over iceoryx2 shared memory: the adversary (the scheduler) decides γ_i and\n\
    sends plant_sim the request for instant i ahead; plant_sim integrates up to t_i as soon as\n\
    action i − 1 is in and publishes the state at T0 + t_i/speed; the adversary adds δ_i to the\n\
    normalized observation and releases the controller, whose action plant_sim applies at t_i\n\
    (ideal) or at its measured arrival (faithful). open-loop + ideal reproduces the offline total\n\
    reward bit for bit, and so does online + ideal in lockstep with --planning partition. Online,\n\
    each search's budget is fitted to the wall time it has (reported); a speed at which not even\n\
    one rollout fits is refused (exit 2). The summary gives the damage kept: (clean − real time) ÷\n\
    (clean − offline). If any process dies the others are stopped and zo exits 1 naming it.")]
pub struct ReplayArgs {
    /// The schedule from `zo optimize`.
    #[arg(long, value_name = "SCHEDULE.json")]
    pub schedule: PathBuf,
    /// The victim bundle the schedule was made for (`builtin`: the default victim).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// open-loop (replay δ_i), closed-loop (PGD online toward the schedule's a*_i) or online
    /// (the adversary process runs the Zero-One search itself with the schedule's settings,
    /// re-planning the τ steps ahead from each state it observes: with faithful actuation at
    /// speed 1 it kept 98% / 107% of the offline damage (obs, five seeds; obs+time 100% /
    /// 99%) on the paper's HalfCheetah Nominal / ATLA networks, against 48% / 4% open-loop and
    /// 65% / 11% closed-loop; docs/realtime.md's table).
    #[arg(long, default_value_t = ReplayMode::OpenLoop)]
    pub mode: ReplayMode,
    /// Online: the episode's length (default: the schedule's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Online: how the adversary process plans. receding (the default): every
    /// --replan-every steps it re-plans the τ steps ahead from the state it just observed,
    /// continuing the plan in force (each plan acts within a few steps of the state it was
    /// made from). partition: plans partition k + 1 while partition k runs, from a state
    /// predicted a whole partition ahead (--refinements correct it). Measured in docs/realtime.md's
    /// real-time table (docs/results/realtime).
    #[arg(long, default_value_t = adversary::online::PlanningKind::Receding)]
    pub planning: adversary::online::PlanningKind,
    /// Online, receding: re-plan every this many steps, 1 ≤ k < τ. The plan made from the
    /// state at instant i is read at step i + k + 1, so each search has k control periods of
    /// wall time (a larger k buys a larger budget per search with a staler state). Default:
    /// the smallest k from the threat's own whose wall time fits two rollouts of the search,
    /// measured before the run. The threat's own is 1 for obs (HalfCheetah ATLA: 122% of the
    /// damage kept, 117% every 2 steps) and 4 for the threats that shift time (HalfCheetah
    /// ATLA obs+time, seeds 0 and 1: 86% / 81% every step, 92% / 93% every 3, 100% / 101%
    /// every 4, 89% / 82% every 6). So obs gets 1 on HalfCheetah at speed 1 and 2 on Walker2d,
    /// whose rollouts take ~4 ms of its 8 ms period; in lockstep, the threat's own.
    #[arg(long)]
    pub replan_every: Option<usize>,
    /// Online on a faithful loop, partition planning: do not refine the next partition's
    /// plan from states observed in the running one (as --refinements 0; see --refinements).
    #[arg(long)]
    pub no_refine: bool,
    /// Online on a faithful loop, partition planning: how many times to refine the next partition's plan, from
    /// states observed at evenly spaced points of the running one; each refinement predicts
    /// the partition's start from a nearer state and continues the plan from there, keeping
    /// the better. Measured on HalfCheetah Nominal (seeds 0..2, speed 1): 9 (every 2 steps of
    /// τ = 20) kept 80% of the offline damage over nine runs, 3 kept 78%, 1 (halfway) 68%, 19 79%.
    #[arg(long, default_value_t = adversary::online::REFINEMENTS)]
    pub refinements: usize,
    /// Online: the planner's threads (default: all cores; the real-time processes preempt them).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write what the run applied (γ, δ, a*) and the rewards the plant paid, as a schedule
    /// (`zo eval --attack schedule:` replays it offline).
    #[arg(long, value_name = "SCHEDULE.json")]
    pub save_schedule: Option<PathBuf>,
    #[command(flatten)]
    pub real_time: RealTimeArgs,
    #[arg(long)]
    pub json: bool,
    /// Set by `zo live --attack zhang:`: the adversary process derives δ online with it.
    #[arg(skip)]
    pub learned: Option<PathBuf>,
    /// Set by `zo live`: what the summary calls the run (default: the schedule's replay).
    #[arg(skip)]
    pub title: Option<String>,
}

/// How the three real-time processes run (shared by `zo replay` and `zo live`).
#[derive(Debug, Clone, Args)]
pub struct RealTimeArgs {
    /// ideal (action i applied at t_i) or faithful (at its measured arrival).
    #[arg(long, default_value_t = Actuation::Ideal)]
    pub actuation: Actuation,
    /// Wall-time scale (50: HalfCheetah's 50 ms period takes 1 ms); 0 = lockstep, as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// The built-in controller's engine: evaluator (f64, the offline arithmetic; the default)
    /// or tract (f32 ONNX runtime).
    #[arg(long)]
    pub engine: Option<EngineKind>,
    /// Run this program as the controller instead of the built-in one: a command line (run
    /// by /bin/sh, so quotes work) whose process keeps the contract in schedules/IPC.md. It
    /// gets the session and the widths in ZO_* environment variables and is supervised like
    /// the built-in controller: exiting before the run's end, hanging past the silence limit
    /// or sending a malformed action stops the run (exit 1) naming it. Examples:
    /// examples/controllers/python and examples/controllers/c.
    #[arg(long, value_name = "'PROGRAM ARGS…'")]
    pub controller_cmd: Option<String>,
    /// Record every message and timing sample to this MCAP file (open it in Foxglove).
    #[arg(long, value_name = "OUT.mcap")]
    pub mcap: Option<PathBuf>,
    /// Serve the run live over Foxglove's WebSocket protocol while it runs (in Foxglove: Open
    /// connection → Foxglove WebSocket); the address defaults to 127.0.0.1:8765, port 0 picks
    /// a free one (printed). The same topics as the MCAP; both can be asked for at once.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = zo_recording::live::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
    /// How often the robot's pose (`/plant/transforms`, its trails) is recorded and served, per
    /// second of wall time: a viewer draws at display rate, and the full state of every step is
    /// in /plant/state. 0: every step (at 1 kHz the poses were most of a recording's size).
    /// The last pose of the run is always written.
    #[arg(long, default_value_t = zo_recording::recorder::SCENE_HZ, value_name = "HZ", allow_negative_numbers = true)]
    pub scene_hz: f64,
    /// How each process waits for a message it knows is due: poll (sleep until 100 µs
    /// before it, then poll shared memory, yielding between polls: measured here ~22 µs a hop
    /// p50 at speed 1 and ~5 µs in lockstep, at 0.2–0.5% of a CPU per process) or event
    /// (block on iceoryx2's wake-up event: no CPU while waiting, but a process wake-up per
    /// hop, ~85 µs p50 here; kept to measure the difference).
    #[arg(long, default_value_t = WaitKind::Poll)]
    pub wait: WaitKind,
    /// With --wait poll: how long past its due instant a message is polled for before the
    /// process blocks on the event (bounds the CPU a late message costs; < the period).
    #[arg(long, default_value_t = 200.0)]
    pub poll_window_us: f64,
    /// Pin the processes' real-time threads: PLANT,ADVERSARY,CONTROLLER CPU numbers (e.g.
    /// 0,1,1), or none (the default: on this project's 2-vCPU VM pinning measured no better,
    /// since a switch between two processes sharing a vCPU costs tens of µs either way).
    #[arg(long, default_value = "none")]
    pub pin: String,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo live --env HalfCheetah-v4 --policy builtin --attack alternating-jitter --speed 5\n  \
    zo live --env HalfCheetah-v4 --policy nominal.onnx --attack zhang:nominal-zhang.onnx --actuation faithful --json\n  \
    zo live --env Hopper-v4 --policy builtin --speed 1 --mcap clean.mcap\n  \
    zo live --env HalfCheetah-v4 --policy nominal.onnx --attack zero-one --threat obs+time --actuation faithful\n\n\
    The same three processes as `zo replay`, for an attack with no schedule: the episode from\n\
    --seed's start runs once offline to fix the baseline's γ and δ (and the reference reward),\n\
    then in real time. Jitter and random δ do not depend on the state, so the processes replay\n\
    them; Zhang's adversary runs online in the adversary process on the state it observes.\n\
    zero-one runs the search offline at the full budget (the reference), then online in the\n\
    adversary process (as `zo replay --mode online`). With ideal actuation the real-time total\n\
    equals the offline one bit for bit (zero-one: in lockstep).")]
pub struct LiveArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim bundle (`builtin`: the default victim compiled into zo: HalfCheetah, Hopper and DubinsRejoin).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// none, random-obs, zhang:ADVERSARY.onnx, random-jitter, alternating-jitter,
    /// measured-jitter:FILE (see zo eval --help) or zero-one (the Zero-One search run online by
    /// the adversary process; see --threat, --budget).
    #[arg(long, default_value = "none")]
    pub attack: String,
    #[command(flatten)]
    pub measured: MeasuredFlags,
    /// zero-one: the search's settings, as `zo optimize` takes them (`--threat` required;
    /// online, each re-plan's budget is fitted down to the wall time it has, and the offline
    /// reference runs the full budget). The design protocol only: the real-time loop is the
    /// real plant.
    #[command(flatten, next_help_heading = "Zero-One search (--attack zero-one)")]
    pub search: SearchFlags,
    /// The episode's starting state (and the random baselines' stream).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub real_time: RealTimeArgs,
    /// Keep the schedule the run was derived from (zo-schedule/1, `search: baseline`); for
    /// zero-one, the schedule of what the online attack applied.
    #[arg(long, value_name = "SCHEDULE.json")]
    pub save_schedule: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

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

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Plant stepping against bare mj_step, and snapshot+restore cost, per environment.
    Plant(BenchPlantArgs),
    /// Policy forward and forward+backward latency: tract against the differentiable evaluator.
    Policy(BenchPolicyArgs),
    /// Cost of one Zero-One candidate rollout, split into physics, policy, PGD, optimizer and
    /// restore, against bare MuJoCo stepping measured in the same run.
    Attack(BenchAttackArgs),
    /// The real-time loop's hops and actuation error at 1 kHz, 125 Hz and 20 Hz, each beside
    /// the machine's floor for the same design measured in the same minute.
    Realtime(BenchRealtimeArgs),
    /// One member of a floor ring (`zo bench realtime` starts three).
    #[command(hide = true)]
    FloorMember(BenchFloorMemberArgs),
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo bench realtime            # ~3 minutes: 1 kHz × 5000, 125 Hz × 1000, 20 Hz × 1000 instants\n  \
    zo bench realtime --quick    # seconds: the same runs, short\n  \
    zo bench realtime --rates 1000 --json\n\n\
    Per rate, in the same minute: a ring of three processes passing a token with the loop's waits\n\
    (sleep to 100 µs before the due instant, then poll, yielding) over plain shared memory, the\n\
    same ring over iceoryx2 with the loop's message types (loaned and read in place, no event),\n\
    then the loop (`zo live`, built-in victim, clean, faithful actuation). Ratios loop ÷ floor:\n\
    hops against hops, the loop's actuation error against the ring's chain of three hops.\n\
    Goal: ≤ 1.5 at p50 and ≤ 2 at p99. Run it on an idle machine: anything beside it moves both.")]
pub struct BenchRealtimeArgs {
    /// Only these rates (Hz; of 1000, 125, 20).
    #[arg(long, value_delimiter = ',', value_name = "HZ,...")]
    pub rates: Option<Vec<u32>>,
    /// Instants per run (default per rate: 5000 at 1 kHz, 1000 at 125 and 20 Hz).
    #[arg(long)]
    pub instants: Option<usize>,
    /// Short runs (300, 60 and 20 instants): checks the bench runs, measures little.
    #[arg(long)]
    pub quick: bool,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchFloorMemberArgs {
    #[arg(long)]
    pub transport: schedules::floor::Transport,
    #[arg(long)]
    pub session: String,
    #[arg(long)]
    pub period_ns: u64,
    #[arg(long)]
    pub instants: u64,
    #[arg(long)]
    pub t0_ns: u64,
    #[arg(long)]
    pub member: usize,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Example:\n  \
    zo bench attack --env HalfCheetah-v4 --policy nominal.onnx --json\n\n\
    ratio = (wall time per rollout) ÷ (bare mj_step time for the same number of control steps);\n\
    1.0 would mean the attack costs nothing beyond the physics. Runs on one thread.")]
pub struct BenchAttackArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, default_value = "HalfCheetah-v4", value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim (default: the shipped default victim for the env).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: Option<PathBuf>,
    #[arg(long, default_value = "obs")]
    pub threat: Threat,
    #[arg(long, default_value_t = strongest::TAU)]
    pub tau: usize,
    /// Rollouts per partition.
    #[arg(long, default_value_t = 300)]
    pub budget: usize,
    /// Partitions to run (the episode is partitions × tau steps long).
    #[arg(long, default_value_t = 3)]
    pub partitions: usize,
    /// The PGD loss [default: the strongest, directional; targeted is the cheaper inner step
    /// the figures of docs/figures.md were first measured with].
    #[arg(long, default_value_t = strongest::PGD_MODE)]
    pub pgd: PgdMode,
    /// Time a robust search (`zo optimize --robust-draws`): each candidate then runs its
    /// nominal rollout and N shadow replays, and the figures are per candidate.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub robust_draws: usize,
    /// The robust search's shadows: open-loop or closed-loop (`zo optimize --robust-replay`).
    #[arg(long, value_name = "MODE", default_value = "open-loop")]
    pub robust_replay: schedules::ipc::ReplayMode,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchPolicyArgs {
    /// Timed blocks (the median over them is reported).
    #[arg(long, default_value_t = 21)]
    pub blocks: usize,
    /// Calls per block.
    #[arg(long, default_value_t = 2000)]
    pub reps: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchPlantArgs {
    /// Alternating raw/wrapped blocks per environment (the median over them is reported).
    #[arg(long, default_value_t = 21)]
    pub blocks: usize,
    /// Control steps per block.
    #[arg(long, default_value_t = 1000)]
    pub steps_per_block: usize,
    /// Only these environments (default: all four).
    #[arg(long, num_args = 1.., value_parser = parse_env, value_name = "ENV")]
    pub env: Vec<EnvRef>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples (the shipped default victims):\n  \
    zo train --env HalfCheetah-v4 --seed 0 --iterations 400 --out victims/halfcheetah.onnx\n  \
    zo train --env Hopper-v4 --seed 0 --iterations 400 --directions 8 --top 4 --step-size 0.01 --noise 0.025 --out victims/hopper.onnx\n\n\
    The same seed gives the same bundle for any --threads.")]
pub struct TrainArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// ARS iterations (each runs 2 × --directions episodes).
    #[arg(long, default_value_t = 300)]
    pub iterations: usize,
    /// Random directions per iteration (N).
    #[arg(long, default_value_t = 32)]
    pub directions: usize,
    /// Best directions used in the update (b).
    #[arg(long, default_value_t = 4)]
    pub top: usize,
    /// Step size α.
    #[arg(long, default_value_t = 0.02)]
    pub step_size: f64,
    /// Exploration noise ν.
    #[arg(long, default_value_t = 0.03)]
    pub noise: f64,
    /// Hidden tanh layer widths (none: a linear policy, as in ARS).
    #[arg(long, num_args = 0.., value_delimiter = ',')]
    pub hidden: Vec<usize>,
    /// Episode length cap [default: the plant's episode length: its spec's time_limit, as
    /// gymnasium's max_episode_steps (Reacher 50, Pusher 100), else 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    /// Start from this linear policy bundle (its normalizer too), lifted into the --hidden
    /// network: one tanh layer whose first units carry the linear map at a small scale, so
    /// training starts at the linear policy's behavior.
    #[arg(long, value_name = "LINEAR.onnx")]
    pub init: Option<PathBuf>,
    /// Every K iterations, score the current policy on --select-seeds and keep the best
    /// one seen (0: keep the last iterate, as ARS does).
    #[arg(long, default_value_t = 0, value_name = "K")]
    pub select_every: usize,
    /// Held-out starting states for --select-every (keep them apart from evaluation seeds).
    #[arg(long, default_value = "1000..1004", value_parser = parse_seeds)]
    pub select_seeds: Seeds,
    /// Fold the trained normalizer into the first layer and ship an identity normalizer,
    /// so the network reads the env's observation itself and an attack's ε is measured in
    /// it (for envs whose observation is already normalized, as SafeRL's DubinsRejoin).
    #[arg(long)]
    pub fold_normalizer: bool,
    /// Worker threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// CEM's and CMA-ES's tunables; each defaults to the strongest measured setting (CEM: the
/// paper authors' later settings, −1833 against this project's first CEM's −1432, budget
/// 1500, seeds 0..4; docs/results/strength).
#[derive(Debug, Clone, Args)]
pub struct TuningArgs {
    /// CEM generations per partition: the population is --budget over this (at least 10;
    /// measured at 1500: 15 −1833, 10 −1583, 20 −1275).
    #[arg(long, default_value_t = CemSettings::default().generations)]
    pub cem_generations: usize,
    /// CEM's smallest population: small budgets run fewer, larger generations (measured at
    /// budget 200: 40 × 5 −828, 13 × 15 −490).
    #[arg(long, default_value_t = CemSettings::default().min_population)]
    pub cem_min_population: usize,
    /// Share of each CEM generation kept as elites (at least 2).
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().elite_fraction)]
    pub cem_elite: f64,
    /// Weight of the elites' mean and σ in CEM's update (1: replace them, as the authors).
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().smoothing)]
    pub cem_smoothing: f64,
    /// CEM's initial σ per coordinate, in box units (the box is [−1, 1]).
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().initial_std)]
    pub cem_std: f64,
    /// CEM's σ floor, in box units.
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().min_std)]
    pub cem_min_std: f64,
    /// CMA-ES population λ per generation (default: 4 + ⌊3 ln n⌋, Hansen's).
    #[arg(long)]
    pub cma_population: Option<usize>,
    /// CMA-ES's initial step size σ, in box units.
    #[arg(long, allow_negative_numbers = true, default_value_t = CmaSettings::default().initial_sigma)]
    pub cma_sigma: f64,
}

impl TuningArgs {
    pub fn settings(&self) -> Tuning {
        Tuning {
            cem: CemSettings {
                generations: self.cem_generations,
                min_population: self.cem_min_population,
                elite_fraction: self.cem_elite,
                smoothing: self.cem_smoothing,
                initial_std: self.cem_std,
                min_std: self.cem_min_std,
            },
            cma: CmaSettings { population: self.cma_population, initial_sigma: self.cma_sigma },
        }
    }
}

impl SearchFlags {
    /// The threat, which a Zero-One search cannot do without.
    pub fn threat(&self) -> Result<Threat, crate::failure::Failure> {
        self.threat.ok_or_else(|| crate::failure::Failure::bad("--threat is required: obs, time or obs+time"))
    }

    /// Whether every setting of the search itself is left at its default (the episode
    /// length does not change which attack it is).
    pub fn uses_defaults(&self) -> bool {
        self.given().is_empty()
    }

    /// The flags of the search's own settings that differ from the defaults (the threat, ε
    /// and the episode's length aside), in `--help`'s order.
    pub fn given(&self) -> Vec<&'static str> {
        let differs = [
            ("--tau", self.tau != strongest::TAU),
            ("--budget", self.budget != strongest::BUDGET),
            ("--optimizer", self.optimizer.is_some()),
            ("--batch", self.batch.is_some()),
            ("--cem-* or --cma-*", self.tuning.settings() != Tuning::default()),
            ("--warm-start", self.warm_start.is_some_and(|w| w != WarmStart::None)),
            ("--lookahead", self.lookahead.is_some()),
            ("--continuation", self.continuation.is_some()),
            ("--pgd", self.pgd.is_some_and(|p| p != strongest::PGD_MODE)),
            ("--pgd-iters", self.pgd_iters.is_some_and(|i| i != strongest::PGD_ITERATIONS)),
            ("--pgd-step", self.pgd_step.is_some()),
            ("--pgd-start", self.pgd_start.is_some_and(|p| p != strongest::PGD_START)),
            ("--time-prior", self.time_prior.is_some()),
            ("--time-amplitude", self.time_amplitude.is_some()),
            ("--search", self.search != SearchKind::ZeroOne),
            ("--objective", self.objective.is_some()),
            ("--screen-restarts", self.screen_restarts != adversary::screen::SCREEN_RESTARTS),
            ("--upright-penalty", self.upright_penalty != strongest::UPRIGHT_PENALTY),
            ("--velocity-weight", self.velocity_weight != strongest::VELOCITY_WEIGHT),
            ("--failure-bonus", self.failure_bonus != strongest::FAILURE_BONUS),
            ("--margin-weight", self.margin_weight != strongest::MARGIN_WEIGHT),
            ("--timing", self.timing.is_some()),
            ("--protocol", self.protocol != Protocol::Design),
            ("--robust-draws", self.robust_draws.is_some()),
            ("--robust-latency", self.robust_latency.is_some()),
            ("--robust-replay", self.robust_replay.is_some()),
        ];
        differs.into_iter().filter(|(_, d)| *d).map(|(flag, _)| flag).collect()
    }
}
