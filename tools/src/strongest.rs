//! The attack defaults `zo` uses: the library's strongest measured configuration
//! ([`adversary::strongest`], re-exported), and the observation budget's rule worded with
//! its flag.

pub use adversary::strongest::*;
use plant_sim::EnvRef;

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
/// `--steps` and `--out`), every setting spelled out: what a report records per row. Flag
/// text is `zo`'s; the library's [`Search`] is typed.
pub fn flags(search: &Search) -> String {
    let a = &search.attack;
    let (cem, cma) = (a.tuning.cem, a.tuning.cma);
    let mut f = vec![format!("--protocol {}", a.protocol.as_str()), format!("--threat {}", a.threat.as_str())];
    if a.threat.perturbs_observation() {
        f.push(format!("--eps {}", a.eps));
    }
    f.extend([
        format!("--tau {}", a.tau),
        format!("--budget {}", a.budget),
        format!("--search {}", a.search.as_str()),
        format!("--optimizer {}", a.optimizer.as_str()),
        format!("--batch {}", a.batch),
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
        format!("--warm-start {}", a.warm.as_str()),
        format!("--lookahead {}", a.lookahead),
    ]);
    // Spelled only when set: the records made before it existed keep their flags.
    if a.continuation > 0 {
        f.push(format!("--continuation {}", a.continuation));
    }
    f.extend([
        format!("--pgd {}", a.pgd.mode.as_str()),
        format!("--pgd-iters {}", a.pgd.iterations),
        format!("--pgd-step {}", a.pgd.step),
        format!("--pgd-start {}", a.pgd.start.as_str()),
        format!("--time-prior {}", a.prior.as_str()),
        format!("--timing {}", a.integration.as_str()),
        format!("--objective {}", search.objective),
        format!("--upright-penalty {}", search.terms.upright_penalty),
        format!("--velocity-weight {}", search.terms.velocity_weight),
        format!("--failure-bonus {}", search.terms.failure_bonus),
        format!("--margin-weight {}", search.terms.margin_weight),
    ]);
    if search.screen_restarts != adversary::screen::SCREEN_RESTARTS {
        f.push(format!("--screen-restarts {}", search.screen_restarts));
    }
    f.join(" ")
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
        let lstm = plain.clone().for_victim(&hopper, true);
        assert!(!flags(&plain).contains("--continuation"));
        assert!(flags(&lstm).contains("--lookahead 0 --continuation 20 --pgd"));
        assert_eq!(flags(&plain.clone().for_victim(&hopper, false)), flags(&plain));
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
            }
        }
    }
}
