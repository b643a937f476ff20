//! The paper authors' choice of a partition's best candidate (docs/design.md §3b), for the paper
//! protocol: what `optimize()`'s cost function in their `optimization_attack.py` keeps and
//! what it tells the optimizer, which are not the same thing.
//!
//! Candidates are judged in evaluation order. The value the optimizer sees is the
//! candidate's reward, minus 1000 when a Hopper or Walker2d candidate falls and beats the
//! best reward so far. What is kept as the best differs per env:
//! * HalfCheetah and Ant (not safety-critical): a candidate that beats the best reward and
//!   did not end "done" is kept only if τ further clean-policy steps from its end stay not
//!   done (the look-ahead that keeps the robot upright, so the search finds running
//!   backward); a done candidate is kept only while there is no best yet (without becoming
//!   the reward to beat);
//! * Hopper and Walker2d: the first candidate is kept, then only candidates that fall and
//!   beat the best reward (they want an unsafe trace as soon as possible).

use plant_sim::EnvId;

/// The bonus the authors subtract for a fall on the safety-critical envs.
pub const FALL_BONUS: f64 = 1000.0;

/// One evaluated candidate, as the judge needs it.
#[derive(Debug, Clone, Copy)]
pub struct Verdict {
    /// Σ reward of the candidate's steps (the done step included).
    pub reward: f64,
    /// It ended on the authors' `is_done`.
    pub done: bool,
}

/// The best kept so far.
#[derive(Debug, Clone, PartialEq)]
pub struct Kept {
    pub index: usize,
    pub point: Vec<f64>,
    pub reward: f64,
}

/// The authors' best-tracking state for one partition's search.
#[derive(Debug, Clone)]
pub struct AuthorsJudge {
    safety_critical: bool,
    best_reward: f64,
    best: Option<Kept>,
}

impl AuthorsJudge {
    pub fn new(env: impl Into<Option<EnvId>>) -> AuthorsJudge {
        let safety_critical = matches!(env.into(), Some(EnvId::HopperV4 | EnvId::Walker2dV4));
        // The authors start from 1e10, above any reward a partition can reach.
        AuthorsJudge { safety_critical, best_reward: 1e10, best: None }
    }

    /// Whether [`AuthorsJudge::judge`] runs the look-ahead for a candidate with this verdict
    /// (HalfCheetah and Ant, a not-done candidate that beats the best reward).
    pub fn wants_lookahead(&self, v: &Verdict) -> bool {
        !self.safety_critical && !v.done && v.reward < self.best_reward
    }

    /// Judges candidate `index` at `point`; `lookahead_done` is called (only) when the
    /// authors ran their look-ahead for it, and says whether it reached a done state.
    /// Returns the value the optimizer is told.
    pub fn judge(&mut self, index: usize, point: &[f64], v: Verdict, lookahead_done: impl FnOnce() -> bool) -> f64 {
        let keep = |best: &mut Option<Kept>| *best = Some(Kept { index, point: point.to_vec(), reward: v.reward });
        if v.reward < self.best_reward && !v.done {
            let take =
                if self.wants_lookahead(&v) { !lookahead_done() || self.best.is_none() } else { self.best.is_none() };
            if take {
                self.best_reward = v.reward;
                keep(&mut self.best);
            }
            v.reward
        } else if v.reward < self.best_reward && v.done {
            if self.safety_critical {
                self.best_reward = v.reward;
                keep(&mut self.best);
                v.reward - FALL_BONUS
            } else {
                if self.best.is_none() {
                    keep(&mut self.best);
                }
                v.reward
            }
        } else {
            v.reward
        }
    }

    /// The candidate kept (the first one judged is always kept, so after one `judge` this
    /// is never `None`).
    pub fn best(&self) -> Option<&Kept> {
        self.best.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(reward: f64, done: bool) -> Verdict {
        Verdict { reward, done }
    }

    #[test]
    fn hopper_keeps_the_first_then_only_falls_that_beat_it() {
        let mut j = AuthorsJudge::new(EnvId::HopperV4);
        assert_eq!(j.judge(0, &[0.0], v(50.0, false), || unreachable!()), 50.0);
        assert_eq!(j.judge(1, &[1.0], v(10.0, false), || unreachable!()), 10.0);
        assert_eq!(j.best().unwrap().index, 0, "a lower reward without a fall is not kept");
        assert_eq!(j.judge(2, &[2.0], v(40.0, true), || unreachable!()), 40.0 - FALL_BONUS);
        assert_eq!(j.best().unwrap().index, 2);
        assert_eq!(
            j.judge(3, &[3.0], v(45.0, true), || unreachable!()),
            45.0,
            "no bonus when it does not beat the best"
        );
        assert_eq!(j.best().unwrap().index, 2);
    }

    #[test]
    fn cheetah_keeps_only_candidates_whose_lookahead_stays_up() {
        let mut j = AuthorsJudge::new(EnvId::HalfCheetahV4);
        j.judge(0, &[0.0], v(5.0, true), || unreachable!());
        assert_eq!(j.best().unwrap().index, 0, "a done candidate is kept while nothing else is");
        assert!(j.wants_lookahead(&v(100.0, false)), "a done candidate does not set the reward to beat");
        j.judge(1, &[1.0], v(100.0, false), || true);
        assert_eq!(j.best().unwrap().index, 0, "its look-ahead fell");
        j.judge(2, &[2.0], v(90.0, false), || false);
        assert_eq!(j.best().unwrap().index, 2);
        assert!(!j.wants_lookahead(&v(95.0, false)));
        j.judge(3, &[3.0], v(-4.0, true), || unreachable!());
        assert_eq!(j.best().unwrap().index, 2, "a done candidate never replaces a kept best");
    }
}
