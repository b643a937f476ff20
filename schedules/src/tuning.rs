//! The tunables of the outer optimizers that have any beyond the budget and batch, as
//! schedules record them (`header.search.cem`, `.cma`): plain data, checked here, used by
//! `adversary::optim`.

use serde::{Deserialize, Serialize};

/// One tunable, by name (the command line maps each to its flag).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Knob {
    CemGenerations,
    CemMinPopulation,
    CemElite,
    CemSmoothing,
    CemStd,
    CemMinStd,
    CmaPopulation,
    CmaSigma,
}

/// A tunable that cannot run: which, its value, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{knob:?} = {value}: {reason}")]
pub struct TuningError {
    pub knob: Knob,
    pub value: f64,
    pub reason: String,
}

/// CEM's tunables. Standard deviations are in box units (the search box is [−1, 1]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CemSettings {
    /// Generations per run: the population is the budget over this, but at least
    /// `min_population` (so small budgets run fewer generations).
    pub generations: usize,
    /// The smallest population (absent in schedules written before it existed: 10).
    #[serde(default = "ten")]
    pub min_population: usize,
    /// Share of each generation kept as elites (at least 2 are kept).
    pub elite_fraction: f64,
    /// Weight of the elites' statistics in the update (1: replace, as the authors' code).
    pub smoothing: f64,
    pub initial_std: f64,
    pub min_std: f64,
}

impl CemSettings {
    /// The paper authors' later CEM: 15 generations (pop 100 at budget 1500), 15 % elites,
    /// no smoothing, σ from 0.5 with a floor of 0.04.
    pub const AUTHORS: CemSettings = CemSettings {
        generations: 15,
        min_population: 10,
        elite_fraction: 0.15,
        smoothing: 1.0,
        initial_std: 0.5,
        min_std: 0.04,
    };

    /// This project's first CEM (issue 4): 10 % elites, smoothing 0.7, floor 0.01.
    pub const FIRST: CemSettings = CemSettings {
        generations: 15,
        min_population: 10,
        elite_fraction: 0.1,
        smoothing: 0.7,
        initial_std: 0.5,
        min_std: 0.01,
    };

    /// The strongest measured (docs/results/strength): the authors' settings with a population
    /// of at least 40, which is theirs at budget 1500 (100 × 15) and 40 × 5 at budget 200
    /// (−828 against 13 × 15's −490, HalfCheetah Nominal, seeds 0..9).
    pub const STRONGEST: CemSettings = CemSettings { min_population: 40, ..CemSettings::AUTHORS };

    /// Why the settings cannot run, if they cannot.
    pub fn check(&self) -> Result<(), TuningError> {
        let bad = |knob, value: f64, reason: &str| Err(TuningError { knob, value, reason: reason.into() });
        if self.generations == 0 {
            return bad(Knob::CemGenerations, 0.0, "CEM needs at least one generation");
        }
        if self.min_population < 2 {
            return bad(Knob::CemMinPopulation, self.min_population as f64, "a population needs at least 2");
        }
        if !(self.elite_fraction > 0.0 && self.elite_fraction <= 1.0) {
            return bad(Knob::CemElite, self.elite_fraction, "the elite share must lie in (0, 1]");
        }
        if !(self.smoothing > 0.0 && self.smoothing <= 1.0) {
            return bad(Knob::CemSmoothing, self.smoothing, "the smoothing weight must lie in (0, 1]");
        }
        if !(self.initial_std.is_finite() && self.initial_std > 0.0) {
            return bad(Knob::CemStd, self.initial_std, "the initial σ must be a finite number > 0");
        }
        if !(self.min_std.is_finite() && self.min_std >= 0.0 && self.min_std <= self.initial_std) {
            return bad(Knob::CemMinStd, self.min_std, "the σ floor must lie in [0, the initial σ]");
        }
        Ok(())
    }

    /// The population a `budget`-rollout run uses.
    pub fn population(&self, budget: usize) -> usize {
        (budget / self.generations).max(self.min_population)
    }
}

impl Default for CemSettings {
    fn default() -> CemSettings {
        CemSettings::STRONGEST
    }
}

fn ten() -> usize {
    10
}

/// The tunables of the separable CMA-ES; σ in box units (the box is [−1, 1]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CmaSettings {
    /// Population λ; `None`: Hansen's default 4 + ⌊3 ln n⌋.
    pub population: Option<usize>,
    pub initial_sigma: f64,
}

impl Default for CmaSettings {
    fn default() -> CmaSettings {
        CmaSettings { population: None, initial_sigma: 0.5 }
    }
}

impl CmaSettings {
    /// Why the settings cannot run, if they cannot.
    pub fn check(&self) -> Result<(), TuningError> {
        if let Some(p) = self.population.filter(|&p| p < 2) {
            let reason = "CMA-ES needs a population of at least 2".into();
            return Err(TuningError { knob: Knob::CmaPopulation, value: p as f64, reason });
        }
        if !(self.initial_sigma.is_finite() && self.initial_sigma > 0.0) {
            let reason = "the initial σ must be a finite number > 0".into();
            return Err(TuningError { knob: Knob::CmaSigma, value: self.initial_sigma, reason });
        }
        Ok(())
    }
}

crate::named_enum! {
    /// Where each partition's search starts (CEM and CMA-ES: the others sample their own).
    "warm start", pub enum WarmStart {
        /// The box's centre.
        None = "none",
        /// The previous partition's best point: an attack that found a gait to hold keeps
        /// proposing it.
        Previous = "previous",
    }
}

crate::named_enum! {
    /// Candidates the search tries in each partition besides the optimizer's proposals, kept
    /// when they cost less than its best. The outer search samples the box of offsets, but
    /// the strongest timing attacks sit on its corners: the alternating ±ΔT/2 pattern, which
    /// no sampler finds by chance in 20 dimensions, beats an unprimed search at small budgets.
    "time prior", pub enum TimePrior {
        None = "none",
        /// Both phases of γ = ∓ΔT/2, ±ΔT/2, …, with the observation part of the optimizer's
        /// best (two extra rollouts per partition; threats that shift time only).
        Alternating = "alternating",
    }
}
