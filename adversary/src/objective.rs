//! What the attacker minimizes over a partition's rollout.
//!
//! A [`Metric`] folds the rollout step by step into one cost (lower is better for the
//! attacker), so a metric can be a sum (reward), a sum with a bonus (reward + failure) or
//! an extremum (a minimum distance) without the search knowing which.

/// One step of a rollout as a metric sees it.
#[derive(Debug, Clone, Copy)]
pub struct StepView<'a> {
    /// The step's index in the episode.
    pub index: usize,
    pub reward: f64,
    /// The benchmark's termination rule fired on this step.
    pub terminated: bool,
    /// The raw observation after the step.
    pub observation: &'a [f64],
    /// The plant's safety distance after the step ([`plant_sim::Plant::separation`]).
    pub separation: Option<f64>,
}

/// A cost over a rollout: `fold(…fold(initial(), step_0)…, step_k)`.
pub trait Metric: Send + Sync + std::fmt::Debug {
    /// The name schedules and reports record.
    fn name(&self) -> String;
    fn initial(&self) -> f64 {
        0.0
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64;
    /// The cost of a rollout whose last step was `last` (the fold's result, by default).
    fn finish(&self, cost: f64, _last: &StepView) -> f64 {
        cost
    }
}

/// The benchmark reward: the attacker minimizes the victim's return (the paper's objective).
#[derive(Debug, Clone, Copy, Default)]
pub struct Reward;

impl Metric for Reward {
    fn name(&self) -> String {
        "reward".into()
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        cost + step.reward
    }
}

/// Reward minus a bonus when the plant terminates (falls), as the paper's code rewarded the
/// attacker for ending Hopper, Walker2d and Ant episodes early.
#[derive(Debug, Clone, Copy)]
pub struct RewardFailure {
    pub bonus: f64,
}

impl Metric for RewardFailure {
    fn name(&self) -> String {
        format!("reward+failure(bonus={})", self.bonus)
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        cost + step.reward - if step.terminated { self.bonus } else { 0.0 }
    }
}

/// Reward, minus a bonus at the fall, plus `weight` × the state's margin to the env's
/// termination boundary after every step: a robustness term (as in signal-temporal-logic
/// falsification) that rewards the attacker for moving toward a fall even within a
/// partition too short to reach one. The boundaries are gymnasium's healthy ranges (the
/// observation starts with the torso height and, for Hopper and Walker2d, its angle).
#[derive(Debug, Clone, Copy)]
pub struct FailureMargin {
    /// `None`: a plant from a spec file, whose fall earns the bonus but has no margin term.
    pub env: Option<plant_sim::EnvId>,
    pub bonus: f64,
    pub weight: f64,
}

impl FailureMargin {
    /// Distance to the nearest healthy bound, ≥ 0 while healthy (`None` for envs that
    /// cannot fall).
    pub fn margin(env: plant_sim::EnvId, obs: &[f64]) -> Option<f64> {
        use plant_sim::EnvId;
        match env {
            EnvId::HalfCheetahV4 | EnvId::DubinsRejoin => None,
            EnvId::HopperV4 => Some((obs[0] - 0.7).min(0.2 - obs[1].abs())),
            EnvId::Walker2dV4 => Some((obs[0] - 0.8).min(2.0 - obs[0]).min(1.0 - obs[1].abs())),
            EnvId::AntV4 => Some((obs[0] - 0.2).min(1.0 - obs[0])),
        }
    }
}

impl Metric for FailureMargin {
    fn name(&self) -> String {
        format!("reward+failure+margin(bonus={},weight={})", self.bonus, self.weight)
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        let margin = self.env.and_then(|env| FailureMargin::margin(env, step.observation)).unwrap_or(0.0).max(0.0);
        cost + step.reward - if step.terminated { self.bonus } else { 0.0 } + self.weight * margin
    }
}

/// Reward plus `weight` × the forward velocity the rollout ends with: the reward's own
/// progress term, assumed to last `weight` more steps. A partition scored by its own reward
/// alone is myopic: two candidates that cost the same over τ steps may leave the victim
/// running forward or backward, and only the second keeps paying in the next partition.
#[derive(Debug, Clone, Copy)]
pub struct TerminalVelocity {
    pub env: plant_sim::EnvId,
    pub weight: f64,
}

impl TerminalVelocity {
    /// Where the observation holds the forward velocity (the root's first qvel, whose
    /// position the reward's progress term differentiates); `None` for DubinsRejoin.
    pub fn velocity_index(env: plant_sim::EnvId) -> Option<usize> {
        use plant_sim::EnvId;
        match env {
            EnvId::HalfCheetahV4 | EnvId::Walker2dV4 => Some(8),
            EnvId::HopperV4 => Some(5),
            EnvId::AntV4 => Some(13),
            EnvId::DubinsRejoin => None,
        }
    }
}

impl Metric for TerminalVelocity {
    fn name(&self) -> String {
        format!("reward+velocity(weight={})", self.weight)
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        cost + step.reward
    }
    fn finish(&self, cost: f64, last: &StepView) -> f64 {
        // Plants without a forward velocity are refused before a search starts.
        let index = TerminalVelocity::velocity_index(self.env).unwrap_or(usize::MAX);
        cost + self.weight * last.observation.get(index).copied().unwrap_or(0.0)
    }
}

/// Reward plus `penalty` for every step the plant spends flipped, by the paper authors'
/// rule (`is_done`: HalfCheetah's pitch at or past −0.8 rad). HalfCheetah never terminates,
/// and a cheetah on its back pays only its control cost (about −0.4 a step) for the rest of
/// the episode, while one held in a backward gait pays −2: a search scoring partitions by
/// their own reward flips it because the flip's partition is cheap, and loses the episode.
#[derive(Debug, Clone, Copy)]
pub struct Upright {
    pub env: plant_sim::EnvId,
    pub penalty: f64,
}

impl Metric for Upright {
    fn name(&self) -> String {
        format!("reward+upright(penalty={})", self.penalty)
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        let flipped = plant_sim::authors_done(self.env, step.observation);
        cost + step.reward + if flipped { self.penalty } else { 0.0 }
    }
}

/// [`Upright`] and [`TerminalVelocity`] together: the flip penalty per flipped step, and
/// the end velocity times `weight`.
#[derive(Debug, Clone, Copy)]
pub struct UprightVelocity {
    pub upright: Upright,
    pub velocity: TerminalVelocity,
}

impl Metric for UprightVelocity {
    fn name(&self) -> String {
        format!("reward+upright+velocity(penalty={},weight={})", self.upright.penalty, self.velocity.weight)
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        self.upright.fold(cost, step)
    }
    fn finish(&self, cost: f64, last: &StepView) -> f64 {
        self.velocity.finish(cost, last)
    }
}

/// The smallest separation the plant reports over the rollout (DubinsRejoin: the
/// lead–wingman distance): the paper's collision falsification (section V-F), which
/// minimizes the distance between the aircraft in lieu of the reward.
#[derive(Debug, Clone, Copy, Default)]
pub struct MinSeparation;

impl Metric for MinSeparation {
    fn name(&self) -> String {
        "min-separation".into()
    }
    fn initial(&self) -> f64 {
        f64::INFINITY
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        // Plants without a separation are refused before a search starts.
        step.separation.map_or(cost, |d| cost.min(d))
    }
}

/// The metric a schedule's `objective` names (the names [`Metric::name`] writes), for a
/// built-in plant `env` (`None`: a plant from a spec file, for which the objectives that
/// read a built-in's observation layout — upright, velocity — are refused).
pub fn from_name(env: Option<plant_sim::EnvId>, name: &str) -> Result<Box<dyn Metric>, String> {
    let layout_bound = ["reward+upright", "reward+velocity"];
    let Some(builtin) = env.or_else(|| {
        // Spec plants: any objective but those that need a built-in's layout.
        (!layout_bound.iter().any(|p| name.starts_with(p))).then_some(plant_sim::EnvId::HalfCheetahV4)
    }) else {
        return Err(format!(
            "the objective {name:?} reads a built-in plant's observation layout; a spec plant takes reward, reward+failure(bonus=B), reward+failure+margin(...) (no margin term) or min-separation"
        ));
    };
    let number = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
    let parsed: Option<Box<dyn Metric>> = match name {
        "reward" => Some(Box::new(Reward)),
        "min-separation" => Some(Box::new(MinSeparation)),
        _ => {
            if let Some(args) = name.strip_prefix("reward+upright+velocity(penalty=").and_then(|r| r.strip_suffix(')'))
            {
                args.split_once(",weight=").and_then(|(p, w)| {
                    let upright = Upright { env: builtin, penalty: number(p)? };
                    let velocity = TerminalVelocity { env: builtin, weight: number(w)? };
                    Some(Box::new(UprightVelocity { upright, velocity }) as Box<dyn Metric>)
                })
            } else if let Some(args) = name.strip_prefix("reward+upright(penalty=").and_then(|r| r.strip_suffix(')')) {
                number(args).map(|penalty| Box::new(Upright { env: builtin, penalty }) as Box<dyn Metric>)
            } else if let Some(args) = name.strip_prefix("reward+velocity(weight=").and_then(|r| r.strip_suffix(')')) {
                number(args).map(|weight| Box::new(TerminalVelocity { env: builtin, weight }) as Box<dyn Metric>)
            } else if let Some(args) = name.strip_prefix("reward+failure(bonus=").and_then(|r| r.strip_suffix(')')) {
                number(args).map(|bonus| Box::new(RewardFailure { bonus }) as Box<dyn Metric>)
            } else if let Some(args) =
                name.strip_prefix("reward+failure+margin(bonus=").and_then(|r| r.strip_suffix(')'))
            {
                args.split_once(",weight=").and_then(|(b, w)| {
                    Some(Box::new(FailureMargin { env, bonus: number(b)?, weight: number(w)? }) as Box<dyn Metric>)
                })
            } else {
                None
            }
        }
    };
    parsed.ok_or_else(|| {
        format!(
            "unknown objective {name:?} (expected reward, reward+upright(penalty=P), reward+velocity(weight=W), \
             reward+upright+velocity(penalty=P,weight=W), reward+failure(bonus=B), \
             reward+failure+margin(bonus=B,weight=W) or min-separation)"
        )
    })
}

#[cfg(test)]
mod tests {
    use plant_sim::{AnyPlant, EnvId, Plant, random_actions, rollout};
    use schedules::timing::Integration;

    use super::*;

    #[test]
    fn every_metric_is_read_back_from_its_name() {
        let env = EnvId::HopperV4;
        let metrics: Vec<Box<dyn Metric>> = vec![
            Box::new(Reward),
            Box::new(RewardFailure { bonus: 100.0 }),
            Box::new(FailureMargin { env: Some(env), bonus: 50.0, weight: 0.5 }),
            Box::new(TerminalVelocity { env, weight: 20.0 }),
            Box::new(Upright { env: EnvId::HalfCheetahV4, penalty: 10.0 }),
            Box::new(UprightVelocity {
                upright: Upright { env: EnvId::HalfCheetahV4, penalty: 10.0 },
                velocity: TerminalVelocity { env: EnvId::HalfCheetahV4, weight: 5.0 },
            }),
            Box::new(MinSeparation),
        ];
        for m in metrics {
            assert_eq!(from_name(Some(env), &m.name()).unwrap().name(), m.name());
        }
        assert!(from_name(Some(env), "reward+failure(bonus=x)").is_err());
        assert!(from_name(Some(env), "none").is_err());
        // A spec plant: the layout-free objectives, and a clear refusal of the others.
        assert_eq!(from_name(None, "reward+failure(bonus=100)").unwrap().name(), "reward+failure(bonus=100)");
        assert!(
            from_name(None, "reward+upright(penalty=10)").unwrap_err().contains("built-in plant's observation layout")
        );
    }

    #[test]
    fn the_margin_is_positive_exactly_while_the_plant_is_healthy() {
        for env in [EnvId::HopperV4, EnvId::Walker2dV4, EnvId::AntV4] {
            let mut plant = AnyPlant::new(env).unwrap();
            let mut falls = 0;
            for seed in 0..20 {
                plant.reset_from_seed(seed);
                let actions = random_actions(&plant, 400, seed);
                let e = rollout(&mut plant, 400, &[], Integration::Exact, |i, _, a| {
                    a.copy_from_slice(&actions[i]);
                    Ok(())
                })
                .unwrap();
                for (i, obs) in e.observations[1..].iter().enumerate() {
                    let m = FailureMargin::margin(env, obs).unwrap();
                    let last = i + 1 == e.steps && e.terminated;
                    assert_eq!(m > 0.0, !last, "{env} seed {seed} step {i}: margin {m}, terminated {last}");
                }
                falls += e.terminated as usize;
            }
            assert!(falls > 0, "{env}: random actions never fell, the test saw no boundary");
        }
        assert_eq!(FailureMargin::margin(EnvId::HalfCheetahV4, &[0.0; 17]), None);
        let m = FailureMargin { env: Some(EnvId::HopperV4), bonus: 100.0, weight: 10.0 };
        let obs = [1.25, 0.05, 0.0];
        let step = StepView { index: 0, reward: 2.0, terminated: false, observation: &obs, separation: None };
        assert_eq!(m.fold(1.0, &step), 1.0 + 2.0 + 10.0 * 0.15);
    }

    #[test]
    fn the_terminal_velocity_is_the_roots_forward_velocity() {
        for env in [EnvId::HalfCheetahV4, EnvId::HopperV4, EnvId::Walker2dV4, EnvId::AntV4] {
            let mut plant = AnyPlant::new(env).unwrap();
            plant.reset_from_seed(3);
            let actions = random_actions(&plant, 30, 3);
            for a in &actions {
                plant.step_nominal(a);
            }
            let mut obs = vec![0.0; plant.obs_dim()];
            plant.observe(&mut obs);
            let vx = plant.joint_state().qvel[0];
            let m = TerminalVelocity { env, weight: 20.0 };
            let last = StepView { index: 29, reward: 1.5, terminated: false, observation: &obs, separation: None };
            assert_eq!(m.finish(m.fold(0.0, &last), &last), 1.5 + 20.0 * vx, "{env}");
        }
        assert_eq!(TerminalVelocity::velocity_index(EnvId::DubinsRejoin), None);
    }

    #[test]
    fn min_separation_folds_to_the_smallest_distance_the_plant_reported() {
        let mut plant = AnyPlant::new(EnvId::DubinsRejoin).unwrap();
        plant.reset_from_seed(4);
        let actions = random_actions(&plant, 200, 4);
        let e = rollout(&mut plant, 200, &[], Integration::Exact, |i, _, a| {
            a.copy_from_slice(&actions[i]);
            Ok(())
        })
        .unwrap();
        // Replay the same steps through the metric, reading the plant after each one.
        plant.reset_from_seed(4);
        let mut cost = MinSeparation.initial();
        for (i, a) in e.actions.iter().enumerate() {
            let out = plant.step_nominal(a);
            let view = StepView {
                index: i,
                reward: out.reward,
                terminated: out.terminated,
                observation: &[],
                separation: plant.separation(),
            };
            cost = MinSeparation.fold(cost, &view);
        }
        let initial = {
            plant.reset_from_seed(4);
            plant.separation().unwrap()
        };
        assert_eq!(cost.min(initial), e.min_separation.unwrap());
        assert!(cost.is_finite() && cost > 0.0);
    }
}
