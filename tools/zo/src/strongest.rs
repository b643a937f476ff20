//! The attack defaults `zo` uses: the library's strongest measured configuration
//! ([`adversary::strongest`], re-exported), and the observation budget's rule worded with
//! its flag.

use adversary::optim::{CemSettings, CmaSettings, OptimizerKind};
use adversary::search::{SearchKind, TimePrior, WarmStart};
pub use adversary::strongest::*;
use plant_sim::EnvRef;
use schedules::protocol::Protocol;
use schedules::schedule::{PgdSettings, Threat};
use schedules::timing::Integration;

/// `--eps` as given, else [`default_eps`]; a threat that perturbs no observation needs
/// none (0). A spec plant without `[attack] eps` asks for the flag.
pub fn eps(given: Option<f64>, env: &EnvRef, perturbs_observation: bool) -> crate::failure::CmdResult<f64> {
    match (given, default_eps(env)) {
        (Some(e), _) | (None, Some(e)) => Ok(e),
        (None, None) if !perturbs_observation => Ok(0.0),
        (None, None) => crate::failure::bad_input(format!(
            "--eps: {env} has no default observation budget (its spec sets no [attack] eps); give --eps"
        )),
    }
}

/// The `zo optimize` flags that run `search` (with `--env`, `--policy`, `--seed`,
/// `--steps` and `--out`), every setting spelled out. Flag text is `zo`'s; the library's
/// [`Search`] is typed, and a record keeps its [`SearchRecord`].
pub fn flags(search: &Search) -> String {
    SearchRecord::of(search).flags()
}

/// One search's settings as a record keeps them (a report's `settings.json`, per row):
/// every setting of [`Search`] that decides its episodes, typed. [`SearchRecord::flags`]
/// spells it as the flags that run it; [`SearchRecord::from_flags`] reads that text back
/// (the form records were written in before).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchRecord {
    pub protocol: Protocol,
    pub threat: Threat,
    /// The observation budget (none for the time threat).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps: Option<f64>,
    pub tau: usize,
    pub budget: usize,
    pub search: SearchKind,
    pub optimizer: OptimizerKind,
    pub batch: usize,
    pub cem: CemSettings,
    pub cma: CmaSettings,
    pub warm_start: WarmStart,
    pub lookahead: usize,
    /// 0 (none) is left out, as records made before it existed have it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub continuation: usize,
    pub pgd: PgdSettings,
    pub time_prior: TimePrior,
    pub timing: Integration,
    pub objective: String,
    pub upright_penalty: f64,
    pub velocity_weight: f64,
    pub failure_bonus: f64,
    pub margin_weight: f64,
    /// The objective screen's restarts; the default is left out.
    #[serde(default = "default_restarts", skip_serializing_if = "is_default_restarts")]
    pub screen_restarts: u32,
    /// The partition lengths screened beside τ; none is left out.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub screen_taus: Vec<usize>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn default_restarts() -> u32 {
    adversary::screen::SCREEN_RESTARTS
}

fn is_default_restarts(n: &u32) -> bool {
    *n == adversary::screen::SCREEN_RESTARTS
}

impl SearchRecord {
    pub fn of(search: &Search) -> SearchRecord {
        let a = &search.attack;
        SearchRecord {
            protocol: a.protocol,
            threat: a.threat,
            eps: a.threat.perturbs_observation().then_some(a.eps),
            tau: a.tau,
            budget: a.budget,
            search: a.search,
            optimizer: a.optimizer,
            batch: a.batch,
            cem: a.tuning.cem,
            cma: a.tuning.cma,
            warm_start: a.warm,
            lookahead: a.lookahead,
            continuation: a.continuation,
            pgd: PgdSettings { mode: a.pgd.mode, iterations: a.pgd.iterations, step: a.pgd.step, start: a.pgd.start },
            time_prior: a.prior,
            timing: a.integration,
            objective: search.objective.clone(),
            upright_penalty: search.terms.upright_penalty,
            velocity_weight: search.terms.velocity_weight,
            failure_bonus: search.terms.failure_bonus,
            margin_weight: search.terms.margin_weight,
            screen_restarts: search.screen_restarts,
            screen_taus: search.screen_taus.clone(),
        }
    }

    /// The settings as `zo optimize`'s flags, every one spelled out (the continuation, the
    /// screen's restarts and its partition lengths only when set).
    pub fn flags(&self) -> String {
        let (cem, cma) = (self.cem, self.cma);
        let mut f =
            vec![format!("--protocol {}", self.protocol.as_str()), format!("--threat {}", self.threat.as_str())];
        if let Some(eps) = self.eps {
            f.push(format!("--eps {eps}"));
        }
        f.extend([
            format!("--tau {}", self.tau),
            format!("--budget {}", self.budget),
            format!("--search {}", self.search.as_str()),
            format!("--optimizer {}", self.optimizer.as_str()),
            format!("--batch {}", self.batch),
            format!("--cem-generations {}", cem.generations),
            format!("--cem-min-population {}", cem.min_population),
            format!("--cem-elite {}", cem.elite_fraction),
            format!("--cem-smoothing {}", cem.smoothing),
            format!("--cem-std {}", cem.initial_std),
            format!("--cem-min-std {}", cem.min_std),
        ]);
        if let Some(p) = cma.population {
            f.push(format!("--cma-population {p}"));
        }
        f.extend([
            format!("--cma-sigma {}", cma.initial_sigma),
            format!("--warm-start {}", self.warm_start.as_str()),
            format!("--lookahead {}", self.lookahead),
        ]);
        if self.continuation > 0 {
            f.push(format!("--continuation {}", self.continuation));
        }
        f.extend([
            format!("--pgd {}", self.pgd.mode.as_str()),
            format!("--pgd-iters {}", self.pgd.iterations),
            format!("--pgd-step {}", self.pgd.step),
            format!("--pgd-start {}", self.pgd.start.as_str()),
            format!("--time-prior {}", self.time_prior.as_str()),
            format!("--timing {}", self.timing.as_str()),
            format!("--objective {}", self.objective),
            format!("--upright-penalty {}", self.upright_penalty),
            format!("--velocity-weight {}", self.velocity_weight),
            format!("--failure-bonus {}", self.failure_bonus),
            format!("--margin-weight {}", self.margin_weight),
        ]);
        if self.screen_restarts != adversary::screen::SCREEN_RESTARTS {
            f.push(format!("--screen-restarts {}", self.screen_restarts));
        }
        if !self.screen_taus.is_empty() {
            let taus: Vec<String> = self.screen_taus.iter().map(usize::to_string).collect();
            f.push(format!("--screen-taus {}", taus.join(",")));
        }
        f.join(" ")
    }

    /// The settings a record of `env` kept as flag text. The text spells every setting, so
    /// the victim's defaults do not enter (an absent `--continuation` is none).
    pub fn from_flags(env: &EnvRef, text: &str) -> Result<SearchRecord, String> {
        use clap::Parser;
        #[derive(Parser)]
        struct Flags {
            #[command(flatten)]
            search: crate::cli::SearchFlags,
        }
        let parsed = Flags::try_parse_from(std::iter::once("zo").chain(text.split_whitespace()))
            .map_err(|e| format!("`{text}`: {}", e.kind()))?;
        let search = crate::optimize::search_of(env, &parsed.search, false).map_err(|e| format!("`{text}`: {e}"))?;
        Ok(SearchRecord::of(&search))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant_sim::EnvId;
    use schedules::protocol::Protocol;
    use schedules::schedule::Threat;

    #[test]
    fn a_recurrent_victims_continuation_is_spelled_only_when_set() {
        let hopper = EnvRef::Builtin(EnvId::HopperV4);
        let plain = Search::strongest(Protocol::Design, &hopper, Threat::Observation, 0.075, 20, 1500);
        let lstm = plain.clone().for_victim(&hopper, true, false);
        assert!(!flags(&plain).contains("--continuation"));
        assert!(flags(&lstm).contains("--lookahead 0 --continuation 20 --pgd"));
        assert_eq!(flags(&plain.clone().for_victim(&hopper, false, true)), flags(&plain));
        // τ not given: Hopper screens the authors' long window too, spelled as its flag.
        assert_eq!(flags(&plain.clone().for_victim(&hopper, false, false)), flags(&plain) + " --screen-taus 300");
    }

    #[test]
    fn the_flags_parse_back_into_the_same_search() {
        use clap::Parser;
        #[derive(Parser)]
        struct Flags {
            #[command(flatten)]
            search: crate::cli::SearchFlags,
        }
        for env in [EnvId::HalfCheetahV4, EnvId::HopperV4, EnvId::AntV4] {
            for threat in [Threat::Observation, Threat::Timing, Threat::Combined] {
                let env = EnvRef::Builtin(env);
                let search = Search::strongest(Protocol::Design, &env, threat, 0.1, 20, 1500);
                let text = flags(&search);
                let parsed = Flags::try_parse_from(std::iter::once("x").chain(text.split(' '))).unwrap().search;
                assert_eq!(flags(&crate::optimize::search_of(&env, &parsed, false).unwrap()), text, "{text}");
                // The record's typed form: through JSON and back, and from its flag text.
                let record = SearchRecord::of(&search);
                let json = serde_json::to_string(&record).unwrap();
                assert_eq!(serde_json::from_str::<SearchRecord>(&json).unwrap(), record, "{json}");
                assert_eq!(SearchRecord::from_flags(&env, &text).unwrap(), record, "{text}");
            }
        }
    }
}
