//! The schedule file: one attacked episode, as the offline search found it, for replay.
//!
//! A schedule is JSON (`zo-schedule/1`, specified in `schedules/SCHEDULE.md`): a header that
//! says what it attacks and how it was made (env, policy sha256, threat, ε, ΔT, timing mode,
//! seed, initial state, search settings, tool version), the per-step offsets γ, perturbations
//! δ, targets a*, predicted rewards and observations, and a summary.
//!
//! Loading re-checks every bound with its own code, independent of the optimizer that
//! produced the numbers: a schedule edited by hand or by a buggy tool is refused with the
//! field, index and bound named, never clamped. f64 values round-trip bit for bit (shortest
//! representation out, exact parse in), so a replay sees exactly what the search committed.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::protocol::Protocol;
use crate::timing::{BOUND_TOLERANCE, ControlPeriod, Integration, TimingError, validate_offsets};
use crate::tuning::{CemSettings, CmaSettings, TimePrior, WarmStart};

/// The format tag every schedule starts with; bumped on any incompatible change.
pub const FORMAT: &str = "zo-schedule/1";

crate::named_enum! {
    /// Which parts of the loop the attacker controls.
    "threat", pub enum Threat {
        /// Observation δ only (‖δ‖∞ ≤ ε in z space); actuation on the grid.
        Observation = "obs",
        /// Actuation offsets γ only; observations untouched.
        Timing = "time",
        /// Both.
        Combined = "obs+time",
    }
}

impl Threat {
    pub fn perturbs_observation(self) -> bool {
        matches!(self, Threat::Observation | Threat::Combined)
    }
    pub fn shifts_time(self) -> bool {
        matches!(self, Threat::Timing | Threat::Combined)
    }
}

/// A joint-space state (the plant's qpos, qvel) the episode starts from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointState {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
}

crate::named_enum! {
    /// The loss the inner PGD descends (`adversary::pgd`).
    "PGD mode", pub enum PgdMode {
        /// Minimize ‖π(z+δ) − a*‖².
        Targeted = "targeted",
        /// Maximize s·π(z+δ) with s = sign(a*): drive each action to the rail of the target's
        /// orthant (an idealization of what the paper's code did through a classification
        /// loss, about 5× stronger than `targeted`).
        Directional = "directional",
        /// The paper code's own loss, exactly: AdverTorch's untargeted `PGDAttack` with its
        /// default `CrossEntropyLoss(reduction="sum")` on the action means, the target as the
        /// soft label: ascend L(δ) = −Σ_j a*_j · log softmax(π(z+δ))_j (docs/design.md §3b).
        CrossEntropy = "ce",
    }
}

crate::named_enum! {
    /// Where PGD's first iterate starts.
    "PGD start", pub enum PgdStart {
        /// δ = 0: deterministic, the default.
        Zero = "zero",
        /// δ uniform in the ε-ball (AdverTorch's `rand_init`), from a seeded stream.
        Random = "random",
    }
}

crate::named_enum! {
    /// How a schedule was made (`adversary::search::SearchKind` names the two searches).
    "search", pub enum SearchMethod {
        /// Targets a* and PGD (the Zero-One attack).
        ZeroOne = "zero-one",
        /// δ searched directly (the paper's State Optimization baseline).
        State = "state",
        /// Not searched: a baseline's episode (jitter, noise, Zhang's adversary).
        Baseline = "baseline",
    }
}

/// How the inner gradient attack ran (absent for the state search and the time threat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PgdSettings {
    pub mode: PgdMode,
    pub iterations: u32,
    pub step: f64,
    pub start: PgdStart,
}

/// How the schedule was searched; informative, except `tau` (replay tools report it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchSettings {
    pub search: SearchMethod,
    /// The optimizer's name, or the baseline's for `search: baseline`.
    pub optimizer: String,
    /// Rollouts per partition.
    pub budget: usize,
    pub tau: usize,
    pub objective: String,
    pub pgd: Option<PgdSettings>,
    /// CEM's tunables, when the optimizer was CEM (absent in schedules made before they
    /// were recorded: those used [`CemSettings::FIRST`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cem: Option<CemSettings>,
    /// The separable CMA-ES's tunables, when the optimizer was CMA-ES.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cma: Option<CmaSettings>,
    /// Where each partition's search started (absent: the box's centre).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<WarmStart>,
    /// Clean-policy steps a kept candidate had to survive without flipping (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lookahead: Option<usize>,
    /// Clean-policy steps past each candidate's partition whose reward counted in its cost
    /// (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continuation: Option<usize>,
    /// The timing candidates tried beside the optimizer's (threats that shift time; absent
    /// in older files: alternating under our protocol, none under the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_prior: Option<TimePrior>,
    /// Proposals per SRACOS or random-search round (absent: 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub batch: Option<usize>,
    /// Present when the real-time adversary searched online: the schedule then records
    /// what was applied, and the rewards the real plant paid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online: Option<OnlineRun>,
    /// Present when candidates were scored over shadow replays with measured latency
    /// (`zo optimize --robust`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustSettings>,
    /// Present when the objective (and where screened, τ) was chosen for the victim by a
    /// screen (`--objective auto`, `--screen-taus`): every candidate's whole episode at the
    /// screen's budget; `objective` and `tau` above are the kept episode's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub screen: Option<ObjectiveScreen>,
    /// Which independent search of the episode found this schedule (absent: 0, the search
    /// itself; k > 0: one of the objective screen's restarts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart: Option<u32>,
    /// The time threat's window as a fraction of ±ΔT/2 (absent: 1, the whole window): the
    /// worst case at a measured jitter's amplitude (`zo study jitter --measured`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_amplitude: Option<f64>,
}

/// How `--objective auto` chose the objective for one victim and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectiveScreen {
    /// Rollouts per partition of the screen's episodes.
    pub budget: usize,
    /// A candidate whose screen total was at most this share of |lowest| above the lowest
    /// was searched again at the full budget.
    pub contention: f64,
    pub candidates: Vec<ScreenedObjective>,
}

/// One candidate objective's screen episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScreenedObjective {
    pub objective: String,
    /// The partition length the candidate searched at, on every candidate of a screen that
    /// tried more than one (absent: a screen of objectives alone, all at the schedule's `tau`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau: Option<usize>,
    /// Which restart of that objective's screen search (absent: 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart: Option<u32>,
    /// The screen episode's (the lowest of its restarts).
    pub total_reward: f64,
    pub steps: usize,
    /// Every restart's screen total, in restart order (absent: one search).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart_totals: Option<Vec<f64>>,
    /// The full-budget search's, for the candidates in contention (absent: not searched
    /// again, or the budget was the screen's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub searched_total_reward: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub searched_steps: Option<usize>,
}

/// What a robust search scored its candidates over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustSettings {
    /// Shadow replays beside the nominal rollout.
    pub draws: usize,
    /// The actuation latency's quantile function: (probability, seconds) points.
    pub latency_quantiles_s: Vec<(f64, f64)>,
    /// Where the latency was measured.
    pub latency_source: String,
    /// Relative size of the shadows' initial-state perturbation.
    pub state_noise: f64,
    /// How the shadows replay a candidate: its δ as the nominal rollout found them
    /// (open-loop, and in records made before it was recorded) or PGD toward its targets
    /// on their own states (closed-loop).
    #[serde(default = "open_loop")]
    pub replay: ReplayMode,
}

crate::named_enum! {
    /// How the adversary process derives δ and γ during a replay (`--mode`).
    "replay mode", pub enum ReplayMode {
        /// Replay the schedule's δ_i and γ_i.
        OpenLoop = "open-loop",
        /// PGD online toward the schedule's a*_i on the state observed.
        ClosedLoop = "closed-loop",
        /// The Zero-One search run online with the schedule's settings.
        Online = "online",
    }
}

fn open_loop() -> ReplayMode {
    ReplayMode::OpenLoop
}

impl SearchSettings {
    /// The settings every search records, with each optional one absent.
    pub fn new(search: SearchMethod, optimizer: &str, budget: usize, tau: usize, objective: &str) -> SearchSettings {
        SearchSettings {
            search,
            optimizer: optimizer.into(),
            budget,
            tau,
            objective: objective.into(),
            pgd: None,
            cem: None,
            cma: None,
            warm_start: None,
            lookahead: None,
            continuation: None,
            time_prior: None,
            batch: None,
            online: None,
            robust: None,
            screen: None,
            restart: None,
            time_amplitude: None,
        }
    }
}

crate::named_enum! {
    /// When the plant applies an action (`--actuation`).
    "actuation", pub enum Actuation {
        /// At its instant t_i, however late it was computed (the benchmark's semantics).
        Ideal = "ideal",
        /// At its measured arrival; the previous action is held until then.
        Faithful = "faithful",
    }
}

/// How an online Zero-One run went (the adversary process planning each partition from
/// the state it observed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnlineRun {
    pub actuation: Actuation,
    pub speed: f64,
    /// The budget each partition's search got (fitted to the wall time it had).
    pub budgets: Vec<usize>,
    /// Steps that ran before their partition's plan was ready (δ = 0, γ = 0 there).
    pub unplanned_steps: usize,
}

/// Everything needed to know what a schedule attacks and to reproduce it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    pub env: String,
    /// For a plant from a spec file: which file, pinned by its hash (absent: a built-in).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_spec: Option<EnvSpecRecord>,
    /// sha256 (hex) of the victim bundle's bytes.
    pub policy_sha256: String,
    pub threat: Threat,
    /// The observation budget in z units (0 for the time threat).
    pub eps: f64,
    /// ΔT = timestep × frame_skip, seconds.
    pub dt: f64,
    pub timestep: f64,
    pub frame_skip: u32,
    pub integration: Integration,
    pub seed: u64,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Width of each δ row when it covers more than the plant's observation (the network's
    /// whole input, e.g. the 111 inputs of the ATLA Ant victims); absent: `obs_dim`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta_dim: Option<usize>,
    /// The evaluation protocol the schedule was made under (absent: `design`).
    #[serde(default, skip_serializing_if = "Protocol::is_design")]
    pub protocol: Protocol,
    pub initial_state: JointState,
    pub search: SearchSettings,
    /// The tool that wrote it, e.g. `zo 0.1.0`.
    pub tool: String,
}

/// The spec file a plant was built from: a replay rebuilds it from there and refuses it if
/// either file changed (its reward, reset or termination could have).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSpecRecord {
    /// The spec file's path as it was loaded; absent for a spec shipped with the tool
    /// (found again by the plant's name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// sha256 (hex) of the spec file and of its MJCF.
    pub sha256: String,
    pub mjcf_sha256: String,
}

impl Header {
    /// Width of each δ row: `delta_dim`, else `obs_dim`.
    pub fn delta_width(&self) -> usize {
        self.delta_dim.unwrap_or(self.obs_dim)
    }

    /// Checks the header on its own and returns its control period.
    fn validate(&self) -> Result<ControlPeriod, ScheduleError> {
        let h = self;
        if h.policy_sha256.len() != 64 || !h.policy_sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(invalid("header.policy_sha256", "expected 64 hexadecimal digits"));
        }
        if h.obs_dim == 0 || h.act_dim == 0 {
            return Err(invalid("header.obs_dim/act_dim", "must be positive"));
        }
        if h.delta_width() < h.obs_dim {
            return Err(invalid("header.delta_dim", format!("{} < obs_dim = {}", h.delta_width(), h.obs_dim)));
        }
        if h.protocol == Protocol::Paper && (h.env == "DubinsRejoin" || h.env_spec.is_some()) {
            return Err(invalid(
                "header.protocol",
                "the paper protocol (its 0.01 s period) applies to the MuJoCo envs only",
            ));
        }
        check_finite("header.eps", &[h.eps])?;
        check_finite("header.dt", &[h.dt])?;
        let period = ControlPeriod::new(h.timestep, h.frame_skip)?;
        if period.dt() != h.dt {
            return Err(invalid("header.dt", format!("{} ≠ timestep × frame_skip = {}", h.dt, period.dt())));
        }
        if h.search.tau == 0 {
            return Err(invalid("header.search.tau", "must be at least 1"));
        }
        check_finite("header.initial_state.qpos", &h.initial_state.qpos)?;
        check_finite("header.initial_state.qvel", &h.initial_state.qvel)?;
        if h.threat.perturbs_observation() {
            if !(h.eps > 0.0) {
                return Err(invalid("header.eps", format!("{} must be positive for threat {}", h.eps, h.threat)));
            }
        } else if h.eps != 0.0 {
            return Err(invalid("header.eps", format!("{} must be 0 for threat {}", h.eps, h.threat)));
        }
        Ok(period)
    }
}

/// Per-step data; row i belongs to control step i.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Steps {
    /// γ_0..γ_N (N + 1 offsets, γ_0 = 0; all zero without the time threat), seconds.
    pub gamma: Vec<f64>,
    /// δ_i in z space (N rows of obs_dim), empty without the observation threat.
    pub delta: Vec<Vec<f64>>,
    /// The targets a*_i in [−1, 1]^act_dim (scaled to the action bounds when applied), one row
    /// per step for the Zero-One observation search, otherwise empty.
    pub target: Vec<Vec<f64>>,
    /// The reward of step i as the search saw it.
    pub predicted_reward: Vec<f64>,
    /// The raw (unperturbed) observation at t_i as the search saw it (N rows of obs_dim).
    pub predicted_observation: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// Σ predicted_reward, summed in step order.
    pub total_reward: f64,
    pub steps: usize,
    /// The episode ended by the benchmark's termination rule (after the last step).
    pub terminated: bool,
}

/// One attacked episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    pub format: String,
    pub header: Header,
    pub steps: Steps,
    pub summary: Summary,
}

#[derive(Debug, thiserror::Error)]
pub enum ScheduleError {
    #[error("cannot read schedule {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path} is not a schedule: {source}")]
    Parse { path: String, source: serde_json::Error },
    #[error("cannot write schedule {path}: {source}")]
    Write { path: String, source: std::io::Error },
    #[error("schedule format is {got:?}, this tool reads {FORMAT:?}")]
    Format { got: String },
    #[error("schedule field {field} = {value} is not a finite number")]
    NonFinite { field: String, value: f64 },
    #[error("schedule field {field} has {got} entries, expected {want} ({why})")]
    Length { field: String, got: usize, want: usize, why: String },
    #[error("schedule field {field} = {value} lies outside its bound {bound} ({why})")]
    OutOfBounds { field: String, value: f64, bound: f64, why: String },
    #[error("schedule field {field}: {message}")]
    Invalid { field: String, message: String },
    #[error("schedule gamma: {0}")]
    Timing(#[from] TimingError),
    #[error("schedule is for {what} {got}, but {want} was given{hint}")]
    Mismatch { what: &'static str, got: String, want: String, hint: String },
}

fn invalid(field: &str, message: impl Into<String>) -> ScheduleError {
    ScheduleError::Invalid { field: field.to_string(), message: message.into() }
}

fn check_finite(field: &str, values: &[f64]) -> Result<(), ScheduleError> {
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((i, &value)) => Err(ScheduleError::NonFinite { field: format!("{field}[{i}]"), value }),
        None => Ok(()),
    }
}

fn check_rows(field: &str, rows: &[Vec<f64>], count: usize, width: usize, why: &str) -> Result<(), ScheduleError> {
    if rows.len() != count {
        return Err(ScheduleError::Length { field: field.into(), got: rows.len(), want: count, why: why.into() });
    }
    for (i, row) in rows.iter().enumerate() {
        let name = format!("{field}[{i}]");
        if row.len() != width {
            return Err(ScheduleError::Length { field: name, got: row.len(), want: width, why: why.into() });
        }
        check_finite(&name, row)?;
    }
    Ok(())
}

/// |v| ≤ bound with at most [`BOUND_TOLERANCE`] of floating-point slack.
fn check_abs_bound(field: &str, rows: &[Vec<f64>], bound: f64, why: &str) -> Result<(), ScheduleError> {
    for (i, row) in rows.iter().enumerate() {
        for (j, &value) in row.iter().enumerate() {
            if value.abs() > bound + BOUND_TOLERANCE {
                return Err(ScheduleError::OutOfBounds {
                    field: format!("{field}[{i}][{j}]"),
                    value,
                    bound,
                    why: why.into(),
                });
            }
        }
    }
    Ok(())
}

/// Sums in step order, as a rollout accumulates its total.
pub fn sequential_sum(values: &[f64]) -> f64 {
    values.iter().fold(0.0, |acc, v| acc + v)
}

impl Schedule {
    /// The schedule of a run that recorded `steps` (γ_0.. and one row per step it took,
    /// possibly more: rows past the last reward are dropped), its summary computed here.
    pub fn assemble(header: Header, mut steps: Steps, terminated: bool) -> Schedule {
        let n = steps.predicted_reward.len();
        steps.gamma.truncate(n + 1);
        steps.delta.truncate(n);
        steps.target.truncate(n);
        steps.predicted_observation.truncate(n);
        let summary = Summary { total_reward: sequential_sum(&steps.predicted_reward), steps: n, terminated };
        Schedule { format: FORMAT.into(), header, steps, summary }
    }

    /// Checks the schedule's internal consistency and every bound (docs/design.md §6). Run on every
    /// load; `write` runs it too, so an invalid schedule is never written.
    pub fn validate(&self) -> Result<(), ScheduleError> {
        if self.format != FORMAT {
            return Err(ScheduleError::Format { got: self.format.clone() });
        }
        let period = self.header.validate()?;
        self.validate_offsets(&period)?;
        self.validate_rows()?;
        self.validate_total()
    }

    /// γ: one offset per instant, inside its window, all zero without the time threat.
    fn validate_offsets(&self, period: &ControlPeriod) -> Result<(), ScheduleError> {
        let (h, s, n) = (&self.header, &self.steps, self.summary.steps);
        if s.gamma.len() != n + 1 {
            let why = format!("{n} steps");
            return Err(ScheduleError::Length { field: "steps.gamma".into(), got: s.gamma.len(), want: n + 1, why });
        }
        validate_offsets(period, &s.gamma)?;
        if !h.threat.shifts_time()
            && let Some((i, &value)) = s.gamma.iter().enumerate().find(|(_, g)| **g != 0.0)
        {
            return Err(ScheduleError::OutOfBounds {
                field: format!("steps.gamma[{i}]"),
                value,
                bound: 0.0,
                why: format!("threat {} does not shift actuation", h.threat),
            });
        }
        Ok(())
    }

    /// δ, a*, the predicted rewards and observations: one row per step, each in its bound.
    fn validate_rows(&self) -> Result<(), ScheduleError> {
        let (h, s, n) = (&self.header, &self.steps, self.summary.steps);
        let delta_dim = h.delta_width();
        if h.threat.perturbs_observation() {
            check_rows("steps.delta", &s.delta, n, delta_dim, "one δ per step, delta_dim (or obs_dim) wide")?;
            check_abs_bound("steps.delta", &s.delta, h.eps, "‖δ‖∞ ≤ ε")?;
        } else {
            check_rows("steps.delta", &s.delta, 0, delta_dim, "no δ without the observation threat")?;
        }
        let targets = if s.target.is_empty() { 0 } else { n };
        if targets > 0 && !(h.threat.perturbs_observation() && h.search.search == SearchMethod::ZeroOne) {
            return Err(invalid("steps.target", "targets belong to the Zero-One observation search only"));
        }
        check_rows("steps.target", &s.target, targets, h.act_dim, "one a* per step, act_dim wide")?;
        check_abs_bound("steps.target", &s.target, 1.0, "targets live in [−1, 1]")?;
        if s.predicted_reward.len() != n {
            return Err(ScheduleError::Length {
                field: "steps.predicted_reward".into(),
                got: s.predicted_reward.len(),
                want: n,
                why: "one reward per step".into(),
            });
        }
        check_finite("steps.predicted_reward", &s.predicted_reward)?;
        check_rows("steps.predicted_observation", &s.predicted_observation, n, h.obs_dim, "one row per step")
    }

    /// The summary's total is the rewards' sum in step order, bit for bit.
    fn validate_total(&self) -> Result<(), ScheduleError> {
        let total = sequential_sum(&self.steps.predicted_reward);
        check_finite("summary.total_reward", &[self.summary.total_reward])?;
        if total.to_bits() != self.summary.total_reward.to_bits() {
            return Err(invalid(
                "summary.total_reward",
                format!("{} ≠ Σ steps.predicted_reward = {total}", self.summary.total_reward),
            ));
        }
        Ok(())
    }

    /// Refuses a schedule made for another env, policy or control period.
    pub fn check_target(&self, env: &str, policy_sha256: &str, period: &ControlPeriod) -> Result<(), ScheduleError> {
        let h = &self.header;
        if h.env != env {
            return Err(ScheduleError::Mismatch {
                what: "env",
                got: h.env.clone(),
                want: env.into(),
                hint: String::new(),
            });
        }
        if h.policy_sha256 != policy_sha256 {
            return Err(ScheduleError::Mismatch {
                what: "the policy with sha256",
                got: h.policy_sha256.clone(),
                want: policy_sha256.into(),
                hint: " (a schedule only replays against the exact bundle it was optimized for)".into(),
            });
        }
        if h.timestep != period.timestep() || h.frame_skip != period.frame_skip() {
            return Err(ScheduleError::Mismatch {
                what: "the control period",
                got: format!("{} s × {}", h.timestep, h.frame_skip),
                want: format!("{} s × {}", period.timestep(), period.frame_skip()),
                hint: String::new(),
            });
        }
        Ok(())
    }

    /// Refuses a schedule made under another protocol than the run's (`flag` names the
    /// option that chose it, for the message).
    pub fn check_protocol(&self, protocol: Protocol, flag: &str) -> Result<(), ScheduleError> {
        if self.header.protocol != protocol {
            return Err(ScheduleError::Mismatch {
                what: "header.protocol",
                got: self.header.protocol.to_string(),
                want: format!("{flag} {protocol}"),
                hint: format!(
                    " (replay a schedule under the protocol it was made with: {flag} {})",
                    self.header.protocol
                ),
            });
        }
        Ok(())
    }

    /// Parses and validates.
    pub fn from_json(text: &str, path: &str) -> Result<Schedule, ScheduleError> {
        let schedule: Schedule =
            serde_json::from_str(text).map_err(|source| ScheduleError::Parse { path: path.into(), source })?;
        schedule.validate()?;
        Ok(schedule)
    }

    pub fn read(path: &Path) -> Result<Schedule, ScheduleError> {
        let name = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| ScheduleError::Read { path: name.clone(), source })?;
        Schedule::from_json(&text, &name)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a schedule always serializes")
    }

    /// Validates, then writes atomically (temporary file beside `path`, then rename), so a
    /// crash or a full disk never leaves half a schedule under the final name.
    pub fn write(&self, path: &Path) -> Result<(), ScheduleError> {
        self.validate()?;
        let mut text = self.to_json();
        text.push('\n');
        atomic_write(path, text.as_bytes())
            .map_err(|source| ScheduleError::Write { path: path.display().to_string(), source })
    }
}

/// Writes `bytes` to a temporary file beside `path` and renames it into place.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path.file_name().ok_or_else(|| std::io::Error::other("the path names no file"))?;
    let tmp = path.with_file_name(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id()));
    let result = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Rng, Stream};

    /// A valid 3-step HalfCheetah-shaped schedule under the combined threat.
    fn sample() -> Schedule {
        let mut rng = Rng::new(9, Stream::Actions);
        let (n, obs, act, eps) = (3, 4, 2, 0.15);
        let period = ControlPeriod::new(0.01, 5).unwrap();
        let row = |rng: &mut Rng, w: usize, b: f64| (0..w).map(|_| rng.uniform_in(-b, b)).collect::<Vec<f64>>();
        let rewards: Vec<f64> = (0..n).map(|_| rng.uniform_in(-3.0, 3.0)).collect();
        Schedule {
            format: FORMAT.into(),
            header: Header {
                env: "HalfCheetah-v4".into(),
                env_spec: None,
                policy_sha256: "ab".repeat(32),
                threat: Threat::Combined,
                eps,
                dt: period.dt(),
                timestep: 0.01,
                frame_skip: 5,
                integration: Integration::Exact,
                seed: 4,
                obs_dim: obs,
                act_dim: act,
                delta_dim: None,
                protocol: Protocol::Design,
                initial_state: JointState { qpos: vec![0.1, -0.2], qvel: vec![1e-300, 5e-324] },
                search: SearchSettings {
                    pgd: Some(PgdSettings { mode: PgdMode::Targeted, iterations: 2, step: eps, start: PgdStart::Zero }),
                    ..SearchSettings::new(SearchMethod::ZeroOne, "sracos", 10, 2, "reward")
                },
                tool: "zo test".into(),
            },
            steps: Steps {
                gamma: vec![0.0, period.max_offset(), -period.max_offset(), 0.0123456789],
                delta: vec![vec![eps, -eps, 0.0, -0.0], row(&mut rng, obs, eps), row(&mut rng, obs, eps)],
                target: (0..n).map(|_| row(&mut rng, act, 1.0)).collect(),
                predicted_reward: rewards.clone(),
                predicted_observation: (0..n).map(|_| row(&mut rng, obs, 1e6)).collect(),
            },
            summary: Summary { total_reward: sequential_sum(&rewards), steps: n, terminated: false },
        }
    }

    fn refused(s: &Schedule) -> String {
        s.validate().expect_err("tampered schedule accepted").to_string()
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let s = sample();
        s.validate().unwrap();
        let back = Schedule::from_json(&s.to_json(), "mem").unwrap();
        assert_eq!(back, s);
        let bits = |v: &Schedule| v.steps.delta.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&s), "-0.0 and subnormals survive");
        assert_eq!(back.header.initial_state.qvel[1].to_bits(), 1);
    }

    #[test]
    fn protocol_and_delta_width_are_recorded_and_old_files_read_as_ours() {
        let s = sample();
        let text = s.to_json();
        assert!(!text.contains("protocol") && !text.contains("delta_dim"), "ours writes what it always wrote");
        let mut paper = s.clone();
        paper.header.protocol = Protocol::Paper;
        let back = Schedule::from_json(&paper.to_json(), "mem").unwrap();
        assert_eq!(back.header.protocol, Protocol::Paper);
        let msg = back.check_protocol(Protocol::Design, "--protocol").unwrap_err().to_string();
        assert!(msg.contains("header.protocol") && msg.contains("--protocol paper"), "{msg}");
        assert!(s.check_protocol(Protocol::Design, "--protocol").is_ok());

        let mut wide = s.clone();
        wide.header.delta_dim = Some(wide.header.obs_dim + 2);
        let msg = wide.validate().unwrap_err().to_string();
        assert!(msg.contains("steps.delta[0]") && msg.contains("delta_dim"), "{msg}");
        wide.steps.delta.iter_mut().for_each(|row| row.extend([0.01, -0.02]));
        wide.validate().unwrap();
        wide.header.delta_dim = Some(1);
        assert!(wide.validate().unwrap_err().to_string().contains("header.delta_dim"));

        let mut dubins = paper;
        dubins.header.env = "DubinsRejoin".into();
        assert!(dubins.validate().unwrap_err().to_string().contains("header.protocol"));
    }

    #[test]
    fn writes_atomically_and_reads_back() {
        let dir = std::env::temp_dir().join(format!("zo-schedule-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.json");
        sample().write(&path).unwrap();
        assert_eq!(Schedule::read(&path).unwrap(), sample());
        let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).collect();
        assert_eq!(leftovers.len(), 1, "no temporary file left behind");
        let mut bad = sample();
        bad.steps.delta[1][0] = 1.0;
        let other = dir.join("bad.json");
        assert!(bad.write(&other).is_err());
        assert!(!other.exists(), "an invalid schedule is never written");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn refuses_every_tampering() {
        let mut s = sample();
        s.steps.delta[2][1] = 0.15 + 2e-12;
        assert!(refused(&s).contains("steps.delta[2][1]"), "{}", refused(&s));
        let mut s = sample();
        s.steps.delta[0][0] = 0.15 + 5e-13; // within the 1e-12 float slack
        s.validate().unwrap();
        let mut s = sample();
        s.steps.gamma[2] = -0.025 - 1e-9;
        assert!(refused(&s).contains("gamma[2]"));
        let mut s = sample();
        s.steps.gamma[0] = 1e-3;
        assert!(refused(&s).contains("gamma[0]"));
        let mut s = sample();
        s.steps.target[1][1] = -1.5;
        assert!(refused(&s).contains("steps.target[1][1]"));
        let mut s = sample();
        s.steps.predicted_observation[0][3] = f64::NAN;
        assert!(refused(&s).contains("not a finite number"));
        let mut s = sample();
        s.steps.delta.pop();
        assert!(refused(&s).contains("steps.delta"));
        let mut s = sample();
        s.steps.predicted_reward[0] += 1.0;
        assert!(refused(&s).contains("summary.total_reward"));
        let mut s = sample();
        s.header.eps = 0.0;
        assert!(refused(&s).contains("header.eps"));
        let mut s = sample();
        s.header.threat = Threat::Observation;
        assert!(refused(&s).contains("does not shift actuation"));
        let mut s = sample();
        s.header.dt = 0.0500001;
        assert!(refused(&s).contains("header.dt"));
        let mut s = sample();
        s.format = "zo-schedule/0".into();
        assert!(refused(&s).contains("format"));
        let mut s = sample();
        s.header.policy_sha256 = "xyz".into();
        assert!(refused(&s).contains("sha256"));
    }

    #[test]
    fn parse_errors_name_the_file() {
        let e = Schedule::from_json("{\"format\": 3}", "x.json").unwrap_err().to_string();
        assert!(e.contains("x.json"), "{e}");
        let mut v: serde_json::Value = serde_json::from_str(&sample().to_json()).unwrap();
        v["header"]["extra"] = 1.into();
        assert!(Schedule::from_json(&v.to_string(), "y.json").is_err(), "unknown fields are refused");
    }

    #[test]
    fn checks_env_policy_and_period() {
        let s = sample();
        let period = ControlPeriod::new(0.01, 5).unwrap();
        s.check_target("HalfCheetah-v4", &"ab".repeat(32), &period).unwrap();
        assert!(s.check_target("Hopper-v4", &"ab".repeat(32), &period).unwrap_err().to_string().contains("env"));
        assert!(
            s.check_target("HalfCheetah-v4", &"cd".repeat(32), &period).unwrap_err().to_string().contains("sha256")
        );
        let other = ControlPeriod::new(0.002, 4).unwrap();
        assert!(s.check_target("HalfCheetah-v4", &"ab".repeat(32), &other).is_err());
    }
}
