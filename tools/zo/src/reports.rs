//! The commands' `--json` outputs, typed: what a script (or a test) reads back from a
//! command is one of these, deserialized with every field checked. Fields are declared in
//! alphabetical order, the order `serde_json` printed the untyped objects in, so the bytes a
//! command prints did not change when it became typed. Reports that nest library structs
//! print through [`sorted`], which gives the same key order whatever the declarations.

use std::path::PathBuf;

use schedules::schedule::{ObjectiveScreen, PgdMode};
use serde::{Deserialize, Serialize};

/// `zo optimize --json`: the search, the episode it attacked, and what it cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizeReport {
    /// Rollouts per partition.
    pub budget: usize,
    /// The search in words (optimizer, PGD, look-ahead, continuation).
    pub configuration: String,
    pub env: String,
    pub eps: f64,
    /// DubinsRejoin: the smallest lead–wingman distance of the replayed episode.
    pub min_separation: Option<f64>,
    /// The objective the schedule was searched with (for `auto`, the screen's choice).
    pub objective: String,
    pub optimizer: String,
    /// DubinsRejoin: how the replayed episode ended (none while it runs).
    pub outcome: Option<String>,
    pub pgd: Option<PgdMode>,
    /// Share of the search's thread time spent in MuJoCo.
    pub physics_fraction: f64,
    pub policy: PathBuf,
    pub policy_sha256: String,
    pub protocol: String,
    /// A robust search's shadow draws per candidate (each candidate then costs 1 + draws
    /// rollouts; `rollouts` counts candidates).
    pub robust_draws: Option<usize>,
    pub rollouts: usize,
    pub rollouts_per_s: f64,
    pub schedule: PathBuf,
    /// `--objective auto`: the screen that chose the objective.
    pub screen: Option<ObjectiveScreen>,
    pub search: String,
    pub seed: u64,
    /// A robust search's shadow replays' total rewards.
    pub shadow_totals: Vec<f64>,
    pub steps: usize,
    pub tau: usize,
    pub terminated: bool,
    pub threads: usize,
    pub threat: String,
    pub total_reward: f64,
    pub wall_s: f64,
}

/// `zo eval --json`: a victim under a baseline or a schedule, per seed and over them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalReport {
    pub attack: String,
    pub env: String,
    /// The observation budget, for the attacks that perturb observations.
    pub eps: Option<f64>,
    pub mean: f64,
    /// `measured-jitter:FILE`: the trace behind the offsets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured: Option<MeasuredReport>,
    /// Per seed, for plants with a separation specification.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_separation: Option<Vec<f64>>,
    /// Per seed, for plants that name how an episode ended ("running": it did not end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcomes: Option<Vec<String>>,
    pub per_seed: Vec<f64>,
    pub policy: PathBuf,
    pub policy_sha256: String,
    pub protocol: String,
    pub seeds: Vec<u64>,
    /// Population standard deviation over the seeds.
    pub std: f64,
    pub steps: Vec<usize>,
}

/// The measured lateness trace a measured-jitter evaluation replayed, and how many offsets
/// the window cut per seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredReport {
    /// Per seed, the offsets the ±ΔT/2 window cut.
    pub clamped: Vec<usize>,
    pub description: String,
    /// Offsets drawn per seed (the episode's whole length).
    pub drawn: usize,
    pub max_us: f64,
    pub order: String,
    pub p50_us: f64,
    pub p99_us: f64,
    pub samples: u64,
    pub scale: f64,
    pub source: String,
    pub window_us: f64,
}

/// `zo rollout --json`: one bare episode, step by step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RolloutReport {
    /// ΔT, the control period in seconds.
    pub control_period_s: f64,
    /// Integrator steps that diverged (MuJoCo's warnings), 0 on a healthy episode.
    pub divergences: u64,
    /// Each step's held duration (s).
    pub durations: Vec<f64>,
    pub env: String,
    /// Each step's actuation instant t_i (s).
    pub instants: Vec<f64>,
    /// The libmujoco version the episode ran on.
    pub mujoco: String,
    /// The observation each step started from.
    pub observations: Vec<Vec<f64>>,
    pub protocol: String,
    /// The initial joint state.
    pub qpos0: Vec<f64>,
    pub qvel0: Vec<f64>,
    pub rewards: Vec<f64>,
    /// The reset seed (none for an episode started from a given state).
    pub seed: Option<u64>,
    pub steps: usize,
    pub terminated: bool,
    /// How held durations were integrated (exact or scaled).
    pub timing: String,
    pub total_reward: f64,
}

/// `zo import-atla --json`: the bundle written from an ATLA release checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportAtlaReport {
    pub bundle: PathBuf,
    pub env: String,
    /// Constant inputs baked into the graph past the env's observation (Ant's contact forces).
    pub input_padding: usize,
    pub inputs: usize,
    pub outputs: usize,
    pub recurrent: bool,
    /// victim or adversary.
    pub role: String,
    pub sha256: String,
    pub source: String,
}

/// `zo import-sb3 --json`: the bundle written from a Stable-Baselines3 model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportSb3Report {
    pub activation: String,
    pub algorithm: String,
    pub bundle: PathBuf,
    pub env: String,
    pub hidden: Vec<usize>,
    pub inputs: usize,
    pub outputs: usize,
    /// The model's settings beyond the weights that shaped the network, in words.
    pub settings: Vec<String>,
    pub sha256: String,
    pub source: String,
    /// Whether VecNormalize's statistics became the normalizer.
    pub vecnormalize: bool,
}

/// `zo recover --json`: the indexed MCAP written from a killed run's `.part`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecoverReport {
    pub attachments: usize,
    pub chunks: u64,
    /// Bytes past the last complete record, left out.
    pub lost_bytes: u64,
    pub messages: u64,
    pub metadata: usize,
    pub out: PathBuf,
    pub part: PathBuf,
    pub per_topic: std::collections::BTreeMap<String, u64>,
    /// What ended the reading before the file's end, if anything.
    pub stopped: Option<String>,
    /// The `.part` was already a finished file.
    pub was_finished: bool,
}

/// `zo train --json`: the default victim trained and written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainReport {
    pub bundle: PathBuf,
    pub env: String,
    pub iterations: usize,
    pub seed: u64,
    /// The iteration whose policy was kept (none: the last).
    pub selected_iteration: Option<usize>,
    pub sha256: String,
    /// The mean shaped return of each iteration.
    pub training_returns: Vec<f64>,
    pub wall_s: f64,
}

/// `zo replay --json` and `zo live --json`: the adversary process's summary of the run, and
/// what zo adds to it. (The summary's fields sit beside the others, so serde cannot refuse
/// unknown ones here; the tests read it back to the very bytes printed instead.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayReport {
    #[serde(flatten)]
    pub run: schedules::summary::RunSummary,
    /// The victim's clean total from the schedule's initial state (absent for a user's
    /// controller), and the share of the offline record's damage the run kept.
    pub clean_reward: Option<f64>,
    pub damage_kept: Option<f64>,
    /// The recording written, and its messages per topic.
    pub mcap: Option<PathBuf>,
    pub mcap_messages: Option<std::collections::BTreeMap<String, u64>>,
}

/// `zo bench attack --json`: where a search's rollout time goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchAttackReport {
    pub attack: adversary::bench::AttackBench,
    pub policy: PathBuf,
}

/// `zo bench policy --json`: the policy runtimes per network size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchPolicyReport {
    pub policy: Vec<controller::bench::PolicyBench>,
}

/// `zo bench plant --json`: each plant's step rate against bare MuJoCo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchPlantReport {
    pub mujoco: String,
    pub plant: Vec<plant_sim::bench::PlantBench>,
}

/// A report as the untyped objects printed it: every object's keys sorted, at every depth
/// (what `serde_json::json!` gave), so nested library structs keep their own field order.
pub fn sorted<T: Serialize>(report: &T) -> serde_json::Value {
    serde_json::to_value(report).expect("a report serializes")
}

/// `zo timing --json`: the wait strategies' lateness side by side, and the files written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingReport {
    pub hdr_log: Option<PathBuf>,
    /// The background load the study ran beside, if any.
    pub load: Option<StressLoad>,
    pub plot: Vec<PathBuf>,
    pub timing: adversary::wait_study::Comparison,
}

/// `stress-ng --cpu N` beside a timing study.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StressLoad {
    pub stress_ng_cpus: usize,
}

/// `zo bench realtime --json`: per rate, the loop against the floor rings measured beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchRealtimeReport {
    pub realtime: Vec<RealtimeRow>,
}

/// One rate of `zo bench realtime`: what ran, the floors, the loop, and loop ÷ floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeRow {
    pub rate_hz: u32,
    pub env: String,
    pub speed: f64,
    pub instants: usize,
    #[serde(rename = "loop")]
    pub looped: LoopFigures,
    pub floor_shm: FloorFigures,
    pub floor_iceoryx2: FloorFigures,
    pub loop_over_shm: FloorRatios,
    pub loop_over_iceoryx2: FloorRatios,
}

/// A floor ring's hop and chain-of-three-hops percentiles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorFigures {
    pub transport: String,
    pub hop_us: schedules::summary::Percentiles,
    pub chain_us: schedules::summary::Percentiles,
}

/// The loop's own figures, from its run summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopFigures {
    pub hop_us: Option<schedules::summary::Percentiles>,
    pub actuation_error_us: Option<schedules::summary::Percentiles>,
    pub hops_us: schedules::summary::HopPercentiles,
    pub deadline_misses: u64,
    pub steps: usize,
    pub busy_fraction: schedules::summary::BusyFraction,
}

/// Loop ÷ floor as [p50, p99] (absent: the loop had no sample).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorRatios {
    pub hop: [Option<f64>; 2],
    pub actuation_vs_chain: [Option<f64>; 2],
}

/// `zo study jitter --json`: the clean episodes, each shape's curve, and the measured rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyJitterReport {
    /// Always "jitter".
    pub study: String,
    pub env: String,
    pub policy: PathBuf,
    pub protocol: String,
    pub seeds: Vec<u64>,
    pub clean: crate::study::Point,
    pub curves: Vec<crate::study::Curve>,
    pub measured: Option<crate::study::measured::Study>,
    pub out: PathBuf,
}

/// The `format` of a jitter study's `study.json`.
pub const STUDY_JITTER_FORMAT: &str = "zo-study-jitter/1";

/// A jitter study's `study.json`: what `--json` prints less the output folder, plus the
/// episode length every episode ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyJitterFile {
    pub format: String,
    pub env: String,
    pub policy: PathBuf,
    pub protocol: String,
    pub seeds: Vec<u64>,
    pub steps: usize,
    pub clean: crate::study::Point,
    pub curves: Vec<crate::study::Curve>,
    pub measured: Option<crate::study::measured::Study>,
}

/// `zo report paper --plan --json`: every episode the report would run, with a stable id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportPlan {
    /// The report's command, canonical (what `--resume` must be given).
    pub command: String,
    pub episodes: Vec<PlannedEpisode>,
    pub total_cost: usize,
}

/// One episode of a report's plan; `id` is what `--only` takes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedEpisode {
    /// Steps, times the budget for a search.
    pub cost: usize,
    pub id: String,
    pub index: usize,
    pub row: String,
    pub seed: u64,
}

/// `zo report dubins --json`: where the study went, its episodes, and its wall time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DubinsReportSummary {
    pub out: PathBuf,
    pub runs: usize,
    pub wall_s: f64,
}

/// A DubinsRejoin study's `report.json`: its settings, rows, thresholds and every run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DubinsReportFile {
    pub format: String,
    pub command: String,
    pub policy: String,
    pub policy_sha256: String,
    pub seeds: Vec<u64>,
    pub budget: usize,
    pub tau: usize,
    pub optimizer: String,
    pub pgd: String,
    pub objective: String,
    pub collision_distance: f64,
    pub eps_grid: Vec<f64>,
    pub rows: Vec<crate::report::dubins::Row>,
    pub thresholds: Vec<crate::report::dubins::Threshold>,
    pub runs: Vec<crate::report::dubins::Run>,
    pub trajectory: DubinsTrajectory,
}

/// The plotted seed: its clean and attacked paths and the schedule that attacked it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DubinsTrajectory {
    pub seed: u64,
    pub eps: f64,
    pub schedule: String,
    pub clean: crate::report::dubins::Paths,
    pub attacked: crate::report::dubins::Paths,
    pub collision: bool,
}

/// `zo report strength --json`, and the study's `study.json`: each configuration's episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrengthStudy {
    pub format: String,
    pub env: String,
    pub policy: PathBuf,
    pub seeds: Vec<u64>,
    pub configurations: Vec<StrengthConfiguration>,
    pub references: Vec<StrengthReference>,
}

/// One configuration of a strength study: its flags as the user wrote them, and its runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrengthConfiguration {
    pub label: String,
    pub flags: String,
    pub n: usize,
    /// Absent while no seed has run.
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub runs: Vec<StrengthRun>,
}

/// One seed of a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrengthRun {
    pub seed: u64,
    pub total_reward: f64,
    pub wall_s: f64,
    pub rollouts: usize,
}

/// A labelled reference line of the study's chart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrengthReference {
    pub name: String,
    pub value: f64,
}

/// A paper report's `report.json`: its settings, every table row under every protocol, the
/// τ sweep and the traces, each number computed from `runs.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperReport {
    pub format: String,
    pub command: String,
    pub settings: crate::report::Settings,
    pub protocols: Vec<String>,
    pub envs: Vec<String>,
    pub seeds: Vec<u64>,
    pub taus: Vec<usize>,
    /// Episodes recorded, and episodes of the plan still to run.
    pub runs: usize,
    pub pending: usize,
    pub rows: Vec<PaperRow>,
    pub tau_sweep: Vec<TauPoint>,
    pub traces: Vec<PaperTrace>,
}

/// One seed's episode in a report row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedResult {
    pub seed: u64,
    pub total_reward: f64,
    pub steps: usize,
}

/// One cell of Tables I–III under one protocol, beside the paper's number.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperRow {
    pub table: String,
    pub env: String,
    pub network: String,
    pub column: String,
    pub label: String,
    /// The row's key in `runs.jsonl` (`paper:` first under the paper protocol).
    pub key: String,
    pub protocol: String,
    /// The observation bound (absent for Table II, time alone).
    pub eps: Option<f64>,
    pub seeds_done: usize,
    pub seeds_planned: usize,
    pub per_seed: Vec<SeedResult>,
    /// Absent while no seed has run.
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub paper_mean: f64,
    pub paper_std: f64,
    /// (clean − attacked) ÷ clean, each side against its own clean row.
    pub damage: Option<f64>,
    pub paper_damage: Option<f64>,
    /// Zero-One rows only: our mean at or below the paper's.
    pub as_damaging_as_paper: Option<bool>,
    /// (ours − paper) over the difference's standard error (ours over the seeds run, the
    /// paper's over its 10 seeds).
    pub z: Option<f64>,
    /// The verdict's words, from enough seeds only.
    pub verdict: Option<String>,
    /// Ant under the design protocol: the mean episode length when it ended at the fall.
    pub ended_at_fall_mean_steps: Option<f64>,
}

/// One τ of the Fig 5 sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TauPoint {
    pub tau: usize,
    pub key: String,
    pub seeds_done: usize,
    pub seeds_planned: usize,
    pub per_seed: Vec<SeedResult>,
    pub mean: Option<f64>,
    pub std: Option<f64>,
}

/// One agent's cumulative reward in Fig 6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperTrace {
    pub name: String,
    pub key: String,
    pub seed: u64,
    pub cumulative_reward: Vec<f64>,
}
