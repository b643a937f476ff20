//! A search's settings ([`AttackConfig`]), checked before anything runs ([`ConfigError`]
//! names the setting at fault), and read back from a schedule's header.

use plant_sim::PlantError;
use schedules::protocol::Protocol;
use schedules::schedule::{Schedule, SearchMethod, Threat};
use schedules::timing::Integration;
use schedules::tuning::{Knob, TimePrior, WarmStart};

use crate::optim::{CemSettings, OptimizerKind, Tuning};
use crate::pgd::Pgd;
use crate::robust::Robustness;

schedules::named_enum! {
    /// How the observation block of u is turned into δ.
    "search", pub enum SearchKind {
        /// Targets a* and PGD (the Zero-One attack).
        ZeroOne = "zero-one",
        /// δ searched directly (the paper's State Optimization baseline).
        State = "state",
    }
}

impl SearchKind {
    /// How a schedule records it.
    pub fn method(self) -> SearchMethod {
        match self {
            SearchKind::ZeroOne => SearchMethod::ZeroOne,
            SearchKind::State => SearchMethod::State,
        }
    }
}

/// Everything a search run depends on (besides the plant, the victim and the metric).
#[derive(Debug, Clone)]
pub struct AttackConfig {
    pub threat: Threat,
    /// Observation budget in z units (ignored by the time threat).
    pub eps: f64,
    pub tau: usize,
    /// Rollouts per partition.
    pub budget: usize,
    pub optimizer: OptimizerKind,
    /// Proposals per optimizer round (SRACOS, random); see [`OptimizerKind::build`].
    pub batch: usize,
    /// CEM's and CMA-ES's tunables.
    pub tuning: Tuning,
    /// Where each partition's search starts.
    pub warm: WarmStart,
    /// Clean-policy steps a candidate must survive past its end before it may become the
    /// partition's best (0: none); one that ends flipped there (the authors' `is_done`) is
    /// told to the optimizer as [`LOOKAHEAD_PENALTY`] dearer. Our protocol only (the
    /// paper's has its own look-ahead).
    pub lookahead: usize,
    /// Clean-policy steps run past each candidate's partition (at most to the episode's
    /// end), whose reward is added to its cost until the plant's stop rule ends them: a
    /// candidate that leaves the victim falling within them is scored with its fall, which
    /// the partition alone cannot see (0: none). Our protocol only.
    pub continuation: usize,
    pub search: SearchKind,
    pub pgd: Pgd,
    pub integration: Integration,
    /// Episode seed: the initial state, and the optimizer's and PGD's streams.
    pub seed: u64,
    pub steps: usize,
    /// Threads evaluating candidates; results do not depend on it.
    pub threads: usize,
    /// Structured candidates tried beside the optimizer's in every partition.
    pub prior: TimePrior,
    /// Ours (docs/design.md §3) or the paper authors' (§3b: their timing, their `is_done`, their
    /// choice of best; the victim should then cover the network's whole input).
    pub protocol: Protocol,
    /// Score each candidate over shadow replays with the loop's latency (`None`: the
    /// nominal rollout alone, the offline-strongest schedule).
    pub robust: Option<Robustness>,
    /// Which independent search of the episode this is: 0 the search itself; k > 0 draws the
    /// optimizer's samples keyed by k too (the objective screen's restarts).
    pub restart: u32,
    /// The time threat's window as a fraction s ∈ (0, 1] of ±ΔT/2: γ within ±s·ΔT/2 (1: the
    /// whole window, the threat of the paper).
    pub time_amplitude: f64,
}

/// What a candidate whose look-ahead ends flipped costs on top of its own cost: more than
/// any partition's reward can differ by, so it is never kept while a candidate that stays
/// up exists.
pub const LOOKAHEAD_PENALTY: f64 = 1e4;

/// A setting of [`AttackConfig`], by its role (the command line maps each to its flag).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Setting {
    Eps,
    Tau,
    Budget,
    Steps,
    Threads,
    Batch,
    Search,
    Optimizer,
    PgdIterations,
    PgdStep,
    /// One of CEM's or CMA-ES's tunables.
    Tuning(Knob),
    WarmStart,
    Lookahead,
    Continuation,
    Integration,
    TimePrior,
    Env,
    Objective,
    Robust,
    RobustReplay,
    TimeAmplitude,
}

impl Setting {
    /// The setting in words, for messages that do not come through the command line.
    pub fn describe(self) -> &'static str {
        match self {
            Setting::Eps => "ε",
            Setting::Tau => "τ",
            Setting::Budget => "budget",
            Setting::Steps => "steps",
            Setting::Threads => "threads",
            Setting::Batch => "batch",
            Setting::Search => "search",
            Setting::Optimizer => "optimizer",
            Setting::PgdIterations => "PGD iterations",
            Setting::PgdStep => "PGD step",
            Setting::Tuning(knob) => match knob {
                Knob::CemGenerations => "CEM generations",
                Knob::CemMinPopulation => "CEM smallest population",
                Knob::CemElite => "CEM elite share",
                Knob::CemSmoothing => "CEM smoothing",
                Knob::CemStd => "CEM initial σ",
                Knob::CemMinStd => "CEM σ floor",
                Knob::CmaPopulation => "CMA-ES population",
                Knob::CmaSigma => "CMA-ES initial σ",
            },
            Setting::WarmStart => "warm start",
            Setting::Lookahead => "look-ahead",
            Setting::Continuation => "continuation",
            Setting::Integration => "integration",
            Setting::TimePrior => "time prior",
            Setting::Env => "env",
            Setting::Objective => "objective",
            Setting::Robust => "robust draws",
            Setting::RobustReplay => "robust replay",
            Setting::TimeAmplitude => "time amplitude",
        }
    }
}

/// Settings that cannot describe an attack: which one, its value, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{} = {value}: {reason}", setting.describe())]
pub struct ConfigError {
    pub setting: Setting,
    pub value: String,
    pub reason: String,
}

impl ConfigError {
    pub(super) fn new(setting: Setting, value: impl std::fmt::Display, reason: impl Into<String>) -> ConfigError {
        ConfigError { setting, value: value.to_string(), reason: reason.into() }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AttackError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Plant(#[from] PlantError),
}

impl AttackConfig {
    /// The settings a search schedule was made with, for `steps` steps on `threads`
    /// threads. Refuses a schedule the search did not make.
    pub fn from_schedule(schedule: &Schedule, steps: usize, threads: usize) -> Result<AttackConfig, AttackError> {
        let h = &schedule.header;
        let search = match h.search.search {
            SearchMethod::ZeroOne => SearchKind::ZeroOne,
            SearchMethod::State => SearchKind::State,
            SearchMethod::Baseline => {
                let reason = "a baseline's episode, not made by the search";
                return Err(ConfigError::new(Setting::Search, "baseline", reason).into());
            }
        };
        let optimizer: OptimizerKind = h
            .search
            .optimizer
            .parse()
            .map_err(|e: String| ConfigError::new(Setting::Optimizer, &h.search.optimizer, e))?;
        let integration = h.integration;
        let pgd = match &h.search.pgd {
            Some(p) => Pgd { mode: p.mode, iterations: p.iterations, step: p.step, start: p.start },
            None => Pgd {
                mode: crate::pgd::PgdMode::Directional,
                iterations: 1,
                step: h.eps.max(1e-9),
                start: crate::pgd::PgdStart::Zero,
            },
        };
        Ok(AttackConfig {
            threat: h.threat,
            eps: h.eps,
            tau: h.search.tau,
            budget: h.search.budget,
            optimizer,
            batch: h.search.batch.unwrap_or(2),
            tuning: Tuning { cem: h.search.cem.unwrap_or(CemSettings::FIRST), cma: h.search.cma.unwrap_or_default() },
            warm: h.search.warm_start.unwrap_or(WarmStart::None),
            lookahead: h.search.lookahead.unwrap_or(0),
            continuation: h.search.continuation.unwrap_or(0),
            search,
            pgd,
            integration,
            seed: h.seed,
            steps,
            threads,
            // Schedules made before the prior was recorded used these.
            prior: h.search.time_prior.unwrap_or(if h.protocol == Protocol::Paper {
                TimePrior::None
            } else {
                TimePrior::Alternating
            }),
            protocol: h.protocol,
            restart: h.search.restart.unwrap_or(0),
            time_amplitude: h.search.time_amplitude.unwrap_or(1.0),
            robust: match &h.search.robust {
                None => None,
                Some(r) => {
                    Some(Robustness::from_settings(r).map_err(|e| ConfigError::new(Setting::Robust, r.draws, e))?)
                }
            },
        })
    }

    /// Refuses settings that cannot describe an attack, naming the setting.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |setting, value: &dyn std::fmt::Display, reason: &str| Err(ConfigError::new(setting, value, reason));
        if self.threat.perturbs_observation() && !(self.eps.is_finite() && self.eps > 0.0) {
            return bad(Setting::Eps, &self.eps, "the observation budget must be a finite number > 0");
        }
        if self.tau == 0 {
            return bad(Setting::Tau, &0, "a partition needs at least one step");
        }
        if self.budget == 0 {
            return bad(Setting::Budget, &0, "each partition needs at least one rollout");
        }
        if self.steps == 0 {
            return bad(Setting::Steps, &0, "the episode needs at least one step");
        }
        if self.threads == 0 {
            return bad(Setting::Threads, &0, "at least one thread is needed");
        }
        if self.batch == 0 {
            return bad(Setting::Batch, &0, "the optimizer must propose at least one point per round");
        }
        if self.protocol == Protocol::Paper {
            if self.threat.shifts_time() && self.integration != Integration::Scaled {
                let why = "the paper protocol integrates every substep at the step's timestep (scaled)";
                return bad(Setting::Integration, &self.integration, why);
            }
            if self.prior != TimePrior::None {
                return bad(Setting::TimePrior, &self.prior, "the paper protocol's search has no time prior (none)");
            }
        }
        if let Err(e) = self.tuning.check() {
            return bad(Setting::Tuning(e.knob), &e.value, &e.reason);
        }
        if self.warm != WarmStart::None && !matches!(self.optimizer, OptimizerKind::Cem | OptimizerKind::CmaEs) {
            return bad(Setting::WarmStart, &self.warm, "only CEM and CMA-ES start from a given point");
        }
        if let Some(r) = &self.robust {
            if r.draws == 0 {
                return bad(Setting::Robust, &0, "a robust search needs at least one shadow replay");
            }
            if self.protocol == Protocol::Paper {
                return bad(Setting::Robust, &r.draws, "the paper protocol scores the nominal rollout alone");
            }
            if r.replay == crate::robust::ReplayMode::Online {
                return bad(Setting::RobustReplay, &r.replay, "shadows replay the schedule: open-loop or closed-loop");
            }
        }
        if !(self.time_amplitude > 0.0 && self.time_amplitude <= 1.0) {
            return bad(Setting::TimeAmplitude, &self.time_amplitude, "a fraction of ±ΔT/2, in (0, 1]");
        }
        if self.lookahead > 0 && self.protocol == Protocol::Paper {
            let why = "the paper protocol has its own look-ahead (τ steps, HalfCheetah and Ant)";
            return bad(Setting::Lookahead, &self.lookahead, why);
        }
        if self.continuation > 0 && self.protocol == Protocol::Paper {
            let why = "the paper protocol scores a candidate by its partition alone";
            return bad(Setting::Continuation, &self.continuation, why);
        }
        if self.search == SearchKind::State && !self.threat.perturbs_observation() {
            let why = format!("it searches δ directly, which the threat {} does not allow", self.threat);
            return bad(Setting::Search, &self.search, &why);
        }
        if self.uses_pgd() {
            if self.pgd.iterations == 0 {
                return bad(Setting::PgdIterations, &0, "PGD needs at least one iteration");
            }
            if !(self.pgd.step.is_finite() && self.pgd.step > 0.0) {
                return bad(Setting::PgdStep, &self.pgd.step, "must be a finite number > 0");
            }
        }
        Ok(())
    }

    /// The search in one line: optimizer and its tunables, inner attack, start, prior.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        let dims = match (self.threat.perturbs_observation(), self.search) {
            (true, SearchKind::State) => "δ searched directly".to_string(),
            (true, SearchKind::ZeroOne) => format!(
                "{} PGD ×{} (step {}, {} start)",
                self.pgd.mode, self.pgd.iterations, self.pgd.step, self.pgd.start
            ),
            (false, _) => "offsets only".to_string(),
        };
        match self.optimizer {
            OptimizerKind::Cem => {
                let c = &self.tuning.cem;
                let population = c.population(self.budget).min(self.budget);
                parts.push(format!(
                    "cem ({} generations of {population}, {} % elites, smoothing {}, σ {} floor {})",
                    self.budget.div_ceil(population),
                    c.elite_fraction * 100.0,
                    c.smoothing,
                    c.initial_std,
                    c.min_std
                ));
            }
            OptimizerKind::CmaEs => {
                let c = &self.tuning.cma;
                let lambda = c.population.map_or("default".to_string(), |p| p.to_string());
                parts.push(format!("cma-es (separable, λ {lambda}, σ {})", c.initial_sigma));
            }
            OptimizerKind::Sracos | OptimizerKind::Random => {
                parts.push(format!("{} (batch {})", self.optimizer, self.batch))
            }
        }
        parts.push(dims);
        if self.warm != WarmStart::None {
            parts.push(format!("warm start {}", self.warm));
        }
        if self.lookahead > 0 {
            parts.push(format!("{}-step upright look-ahead", self.lookahead));
        }
        if self.continuation > 0 {
            parts.push(format!("{}-step clean continuation", self.continuation));
        }
        if self.threat.shifts_time() {
            parts.push(format!("time prior {}", self.prior));
        }
        if let Some(r) = &self.robust {
            parts.push(format!("robust over {} {} shadow replays ({})", r.draws, r.replay, r.source));
        }
        parts.join(", ")
    }

    pub fn uses_pgd(&self) -> bool {
        self.threat.perturbs_observation() && self.search == SearchKind::ZeroOne
    }
}
