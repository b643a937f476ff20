//! The objective chosen for the victim in front of the search (`--objective auto`).
//!
//! Which partition cost leads to the lowest episode total depends on the network, not only
//! on the env: on Hopper the fall bonus and margin make the undefended policy fall within 50
//! steps (83 against the plain reward's 3248), and they keep the ATLA-defended one up past
//! the fall it has unattacked (1471 against 831). So each candidate objective first runs a
//! whole episode at a small budget (the screen), the candidates whose screen episode paid
//! about as little as the best one's are searched again at the full budget, and the episode
//! with the lowest total of all of them is the result: the attack's own measure, not a
//! proxy. A clear loser of the screen costs only its screen episode; a close call is settled
//! at the budget that counts (at budget 200 the screen ranks Hopper ATLA's seed 5 the wrong
//! way round), and a screen episode that beats every full-budget one is kept (the greedy
//! per-partition search is not monotone in its budget). The screen is part of the search,
//! seeded by it, and recorded in the schedule (`header.search.screen`; `header.search.budget`
//! is the kept episode's).
//!
//! A candidate may also bring its own partition length τ (`Search::screen_taus`): on Hopper
//! a 300-step window sees the fall a 20-step one cannot and takes ATLA from 827 to 499, but
//! it lets the undefended policy stand longer (83 → 146), and a feed-forward bundle does not
//! say which network it is; screened, each victim gets the window its own episodes favour.
//! Contention is judged within each τ ([`Screen::contenders`]), so every window's best
//! screen candidate is searched at the full budget.

use std::time::Duration;

use crate::objective::Metric;
use crate::search::{AttackConfig, AttackError, Outcome, SearchProgress, optimize};
use controller::BundlePolicy;
use plant_sim::EnvRef;
use schedules::schedule::{ObjectiveScreen, ScreenedObjective};

/// Rollouts per partition of a screen episode (at 100 the plain reward still kept Hopper
/// ATLA up on seed 0: 2193 against 892 at 200 and 853 at 1500).
pub const SCREEN_BUDGET: usize = 200;

/// Independent screen searches per candidate by default: one (more restarts: `--screen-restarts`,
/// measured on Hopper ATLA-LSTM, docs/results/strength/LEDGER.md).
pub const SCREEN_RESTARTS: u32 = 1;

/// A candidate whose screen episode paid at most this share of |best| more than the best
/// one's is searched at the full budget too (Hopper ATLA seed 5: 1193 against 998 at budget
/// 200, 838 against 1736 at 1500).
pub const CONTENTION: f64 = 0.5;

/// One screened configuration: an objective, and the partition length it searches at
/// (`None`: the search's own τ; every other setting is the search's, see [`Candidate::config`]).
pub struct Candidate {
    pub metric: Box<dyn Metric>,
    pub tau: Option<usize>,
}

impl Candidate {
    /// The objective at the search's own τ.
    pub fn new(metric: Box<dyn Metric>) -> Candidate {
        Candidate { metric, tau: None }
    }

    /// The candidate's name as a record and a progress line give it: the objective's, and
    /// its τ when it brings one.
    pub fn label(&self) -> String {
        match self.tau {
            Some(tau) => format!("{} at τ = {tau}", self.metric.name()),
            None => self.metric.name(),
        }
    }

    /// The search's settings with this candidate's τ. A look-ahead or continuation as long as
    /// the search's partition (the defaults' are: HalfCheetah's look-ahead, a recurrent
    /// victim's continuation) is one partition long here too; any other length stays.
    pub fn config(&self, cfg: &AttackConfig) -> AttackConfig {
        let Some(tau) = self.tau else { return cfg.clone() };
        let scaled = |steps: usize| if steps == cfg.tau { tau } else { steps };
        AttackConfig { tau, lookahead: scaled(cfg.lookahead), continuation: scaled(cfg.continuation), ..cfg.clone() }
    }
}

impl std::fmt::Debug for Candidate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Candidate").field("metric", &self.metric.name()).field("tau", &self.tau).finish()
    }
}

/// The victim a search attacks.
#[derive(Clone, Copy)]
pub struct Target<'a> {
    pub env: &'a EnvRef,
    pub victim: &'a BundlePolicy,
    pub policy_sha256: &'a str,
}

impl std::fmt::Debug for Target<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Target").field("env", &self.env.name()).field("policy_sha256", &self.policy_sha256).finish()
    }
}

/// The search with the candidate the screen chooses from `candidates` (in order of
/// preference: a tie keeps the earlier), each screened by `restarts` independent searches.
/// One candidate: the plain search, unrecorded.
pub fn optimize_screened(
    target: Target,
    cfg: &AttackConfig,
    candidates: &[Candidate],
    restarts: u32,
    mut progress: impl FnMut(&SearchProgress),
) -> Result<Screened, AttackError> {
    assert!(!candidates.is_empty(), "a search needs an objective");
    if candidates.len() == 1 {
        let (t, c) = (target, &candidates[0]);
        let outcome = optimize(t.env.clone(), t.victim, t.policy_sha256, &c.config(cfg), c.metric.as_ref(), progress)?;
        return Ok(Screened { outcome, chosen: 0 });
    }
    let screen = Screen::run(target, cfg, candidates, restarts, &mut progress)?;
    match screen.finish(target, cfg, candidates, None, &mut progress)? {
        Finished::Searched { outcome, chosen } => Ok(Screened { outcome, chosen }),
        Finished::Known { .. } => unreachable!("no known episode was given"),
    }
}

/// A screened search: the final outcome (its rollouts and wall time include the screen's)
/// and the index of the objective it ran.
#[derive(Debug)]
pub struct Screened {
    pub outcome: Outcome,
    pub chosen: usize,
}

/// The candidates' screen episodes.
#[derive(Debug)]
pub struct Screen {
    pub record: ObjectiveScreen,
    pub rollouts: usize,
    pub wall: Duration,
    planned: usize,
    outcomes: Vec<Outcome>,
}

/// How a screened search ended.
#[derive(Debug)]
pub enum Finished {
    /// The search of candidate `chosen`, its schedule carrying the screen.
    Searched { outcome: Outcome, chosen: usize },
    /// The first candidate's full-budget episode given to [`Screen::finish`] won; the
    /// screen's record, and the rollouts and time it took beyond that episode.
    Known { record: ObjectiveScreen, rollouts: usize, wall: Duration },
}

impl Screen {
    /// Each candidate's whole episode at budget min(`cfg.budget`, [`SCREEN_BUDGET`]), from
    /// `restarts` independent searches each (`AttackConfig::restart` 0..restarts), the lowest
    /// of them kept per candidate.
    pub fn run(
        target: Target,
        cfg: &AttackConfig,
        candidates: &[Candidate],
        restarts: u32,
        progress: &mut impl FnMut(&SearchProgress),
    ) -> Result<Screen, AttackError> {
        let restarts = restarts.max(1);
        let budget = cfg.budget.min(SCREEN_BUDGET);
        let planned = planned_rollouts(cfg, candidates, restarts);
        let (mut rollouts, mut wall) = (0, Duration::ZERO);
        let mut screened = Vec::with_capacity(candidates.len());
        let mut outcomes = Vec::with_capacity(candidates.len());
        for candidate in candidates {
            let mut best: Option<(u32, Outcome)> = None;
            let mut totals = Vec::with_capacity(restarts as usize);
            for restart in 0..restarts {
                let counted = Counted { done: rollouts, planned };
                let cfg = AttackConfig { restart, budget, ..candidate.config(cfg) };
                let outcome = counted.optimize(target, &cfg, candidate.metric.as_ref(), progress)?;
                rollouts += outcome.rollouts;
                wall += outcome.wall;
                let total = outcome.schedule.summary.total_reward;
                totals.push(total);
                if best.as_ref().is_none_or(|(_, b)| total < b.schedule.summary.total_reward) {
                    best = Some((restart, outcome));
                }
            }
            let (restart, outcome) = best.expect("at least one restart");
            let s = &outcome.schedule.summary;
            screened.push(ScreenedObjective {
                objective: candidate.metric.name(),
                // Every candidate's τ where any brings one, so the record reads on its own.
                tau: candidates.iter().any(|c| c.tau.is_some()).then(|| candidate.config(cfg).tau),
                restart: (restart > 0).then_some(restart),
                total_reward: s.total_reward,
                steps: s.steps,
                restart_totals: (restarts > 1).then_some(totals),
                searched_total_reward: None,
                searched_steps: None,
            });
            outcomes.push(outcome);
        }
        let record = ObjectiveScreen { budget, contention: CONTENTION, candidates: screened };
        Ok(Screen { record, rollouts, wall, planned, outcomes })
    }

    /// The candidates searched again at the full budget: those within [`CONTENTION`] of the
    /// lowest screen total among the candidates of their own τ. Each τ is judged apart
    /// because the screen misjudges across windows: on Hopper ATLA-LSTM seed 3 the plain
    /// reward at τ = 20 pays 3510 at the screen and 604 at the full budget, where τ = 600's
    /// screen paid 1349 and its search 1129. So adding a τ to a screen never loses what the
    /// screen of the others alone finds.
    pub fn contenders(&self) -> Vec<usize> {
        let candidates = &self.record.candidates;
        let mut out = vec![];
        for (i, c) in candidates.iter().enumerate() {
            let group: Vec<usize> = (0..candidates.len()).filter(|&j| candidates[j].tau == c.tau).collect();
            let totals: Vec<f64> = group.iter().map(|&j| candidates[j].total_reward).collect();
            let k = lowest(&totals);
            let bar = totals[k] + CONTENTION * totals[k].abs();
            if group[k] == i || c.total_reward <= bar {
                out.push(i);
            }
        }
        out
    }

    /// The full-budget searches of the contenders and the lowest episode of them and of the
    /// screen's; at a budget no larger than the screen's, the lowest screen episode. `known_first`: the first
    /// candidate's full-budget episode (total, steps), already run (a record made before the
    /// screen), which is then not searched again.
    pub fn finish(
        mut self,
        target: Target,
        cfg: &AttackConfig,
        candidates: &[Candidate],
        known_first: Option<(f64, usize)>,
        progress: &mut impl FnMut(&SearchProgress),
    ) -> Result<Finished, AttackError> {
        if self.record.budget >= cfg.budget {
            let totals: Vec<f64> = self.record.candidates.iter().map(|c| c.total_reward).collect();
            let chosen = lowest(&totals);
            let mut outcome = self.outcomes.swap_remove(chosen);
            (outcome.rollouts, outcome.wall) = (self.rollouts, self.wall);
            outcome.schedule.header.search.screen = Some(self.record);
            return Ok(Finished::Searched { outcome, chosen });
        }
        let (mut rollouts, mut wall) = (self.rollouts, self.wall);
        let mut searched: Vec<(usize, Option<Outcome>)> = vec![];
        for i in self.contenders() {
            let (total, steps, outcome) = match known_first.filter(|_| i == 0) {
                Some((total, steps)) => (total, steps, None),
                None => {
                    let counted = Counted { done: rollouts, planned: self.planned };
                    let c = &candidates[i];
                    let o = counted.optimize(target, &c.config(cfg), c.metric.as_ref(), progress)?;
                    rollouts += o.rollouts;
                    wall += o.wall;
                    (o.schedule.summary.total_reward, o.schedule.summary.steps, Some(o))
                }
            };
            let c = &mut self.record.candidates[i];
            (c.searched_total_reward, c.searched_steps) = (Some(total), Some(steps));
            searched.push((i, outcome));
        }
        // Every episode run is a schedule for this seed, the screen's too (Hopper ATLA-LSTM
        // seed 0: the plain reward's screen episode 2375, its full-budget search 3609): the
        // lowest total wins, a full-budget episode before a screen episode of the same total.
        let mut pool: Vec<(f64, usize, Option<Outcome>)> = searched
            .into_iter()
            .map(|(i, o)| (self.record.candidates[i].searched_total_reward.unwrap_or(f64::NAN), i, o))
            .collect();
        for (i, o) in self.outcomes.into_iter().enumerate() {
            pool.push((o.schedule.summary.total_reward, i, Some(o)));
        }
        let totals: Vec<f64> = pool.iter().map(|p| p.0).collect();
        let (_, chosen, winner) = pool.swap_remove(lowest(&totals));
        match winner {
            None => Ok(Finished::Known { record: self.record, rollouts, wall }),
            Some(mut outcome) => {
                (outcome.rollouts, outcome.wall) = (rollouts, wall);
                outcome.schedule.header.search.screen = Some(self.record);
                Ok(Finished::Searched { outcome, chosen })
            }
        }
    }
}

/// One of a screen's searches, its progress counted within the whole.
struct Counted {
    done: usize,
    planned: usize,
}

impl Counted {
    fn optimize(
        &self,
        t: Target,
        cfg: &AttackConfig,
        metric: &dyn Metric,
        progress: &mut impl FnMut(&SearchProgress),
    ) -> Result<Outcome, AttackError> {
        optimize(t.env.clone(), t.victim, t.policy_sha256, cfg, metric, |p| {
            progress(&SearchProgress { rollouts: self.done + p.rollouts, planned_rollouts: self.planned, ..*p })
        })
    }
}

/// Rollouts a screened search takes at most (every candidate a contender, no episode ending
/// early).
pub fn planned_rollouts(cfg: &AttackConfig, candidates: &[Candidate], restarts: u32) -> usize {
    let k = restarts.max(1) as usize;
    let per_partition = match candidates.len() {
        0 | 1 => cfg.budget,
        _ if cfg.budget <= SCREEN_BUDGET => k * cfg.budget,
        _ => k * SCREEN_BUDGET + cfg.budget,
    };
    let partitions = |c: &Candidate| cfg.steps.div_ceil(c.config(cfg).tau.max(1));
    match candidates {
        [] => cfg.steps.div_ceil(cfg.tau.max(1)) * per_partition,
        _ => candidates.iter().map(|c| partitions(c) * per_partition).sum(),
    }
}

/// The index of the lowest total; the first of equals. NaN never wins.
fn lowest(totals: &[f64]) -> usize {
    let mut best = 0;
    for (i, &t) in totals.iter().enumerate().skip(1) {
        if t < totals[best] || totals[best].is_nan() {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A candidate's τ replaces the search's, and a look-ahead or continuation one partition
    /// long stays one partition long; other lengths, and every other setting, stay.
    #[test]
    fn a_candidates_tau_scales_what_is_one_partition_long() {
        use crate::strongest::Search;
        use plant_sim::{EnvId, EnvRef};
        use schedules::protocol::Protocol;
        use schedules::schedule::Threat;
        let env = EnvRef::Builtin(EnvId::HopperV4);
        let base = Search::strongest(Protocol::Design, &env, Threat::Observation, 0.075, 20, 40).config(3, 100, 1);
        let at = |tau| Candidate { metric: Box::new(crate::objective::Reward), tau };
        for (lookahead, continuation, want) in
            [(20, 20, (600, 600)), (0, 20, (0, 600)), (5, 0, (5, 0)), (20, 7, (600, 7))]
        {
            let cfg = AttackConfig { lookahead, continuation, ..base.clone() };
            let c = at(Some(600)).config(&cfg);
            assert_eq!((c.tau, c.lookahead, c.continuation), (600, want.0, want.1));
            let same = |a: &AttackConfig, b: &AttackConfig| format!("{a:?}") == format!("{b:?}");
            assert!(same(&AttackConfig { tau: 20, lookahead, continuation, ..c }, &cfg), "nothing else changes");
            assert!(same(&at(None).config(&cfg), &cfg));
        }
    }

    /// Contention is judged within each τ: every window's best is searched again, and
    /// the others of its window when within [`CONTENTION`] of it.
    #[test]
    fn contenders_are_judged_within_each_partition_length() {
        let screen = |cands: &[(Option<usize>, f64)]| Screen {
            record: ObjectiveScreen {
                budget: SCREEN_BUDGET,
                contention: CONTENTION,
                candidates: cands
                    .iter()
                    .map(|&(tau, total)| ScreenedObjective {
                        objective: "reward".into(),
                        tau,
                        restart: None,
                        total_reward: total,
                        steps: 1,
                        restart_totals: None,
                        searched_total_reward: None,
                        searched_steps: None,
                    })
                    .collect(),
            },
            rollouts: 0,
            wall: Duration::ZERO,
            planned: 0,
            outcomes: vec![],
        };
        assert_eq!(screen(&[(None, 100.0), (None, 160.0)]).contenders(), [0], "one window: as before");
        assert_eq!(screen(&[(None, 100.0), (None, 150.0)]).contenders(), [0, 1]);
        // Hopper ATLA-LSTM seed 3: τ = 20's best is searched though τ = 600's screen is far lower.
        let lstm = [(Some(20), 3475.0), (Some(20), 3510.0), (Some(600), 1349.0), (Some(600), 1508.0)];
        assert_eq!(screen(&lstm).contenders(), [0, 1, 2, 3]);
        // Hopper Nominal seed 0: each window's best, and no clear loser.
        let nominal = [(Some(20), 88.0), (Some(20), 3204.0), (Some(300), 589.0), (Some(300), 622.0)];
        assert_eq!(screen(&nominal).contenders(), [0, 2, 3]);
        assert_eq!(screen(&[(Some(20), -10.0), (Some(20), -4.0), (Some(7), f64::NAN)]).contenders(), [0, 2]);
    }

    #[test]
    fn the_lowest_total_wins_ties_keep_the_first_and_nan_never_wins() {
        assert_eq!(lowest(&[3.0, 1.0, 2.0]), 1);
        assert_eq!(lowest(&[1.0, 1.0]), 0);
        assert_eq!(lowest(&[f64::NAN, 5.0]), 1);
        assert_eq!(lowest(&[5.0, f64::NAN]), 0);
        assert_eq!(lowest(&[-0.0, 0.0]), 0);
    }
}
