//! The adversary's work at one instant, apart from pacing and IPC: the offsets to request,
//! the observation to release, and the record of what was applied.

use controller::BundlePolicy;
use schedules::process::Failure;
use schedules::schedule::Header;
use schedules::spool::StepSpool;

use crate::online::PlannerLink;
use crate::sensor::SensorPath;

/// What decides δ_i and γ_{i+1}.
pub enum Attack<'a> {
    /// A schedule's γ, with δ from a sensor path (none for the time threat).
    Scheduled {
        gamma: &'a [f64],
        sensor: Option<Box<dyn SensorPath + 'a>>,
    },
    Online(PlannerLink),
}

/// The adversary's work at each instant, apart from pacing and IPC (copper-rs's split of a
/// task from its runtime): the offsets to request, the observation to release, and the
/// record of what was applied.
pub struct Task<'a> {
    pub(crate) attack: Attack<'a>,
    /// The victim's copy: it normalizes z and carries the recurrent state PGD reads.
    pub(crate) victim: BundlePolicy,
    pub(crate) perturbs: bool,
    pub(crate) records_targets: bool,
    /// γ of the current instant.
    pub(crate) gamma: f64,
    pub(crate) z: Vec<f64>,
    pub(crate) delta: Vec<f64>,
    pub(crate) zs: Vec<f64>,
    pub(crate) shadow: Vec<f64>,
    pub(crate) target_row: Vec<f64>,
    /// What the run applied and observed, per step, on disk while the run lasts (memory
    /// stays flat); only with `--save-schedule`, the one use of it.
    pub(crate) trace: Option<StepSpool>,
}

impl<'a> Task<'a> {
    pub fn new(
        attack: Attack<'a>,
        victim: BundlePolicy,
        h: &Header,
        records_targets: bool,
        save_to: Option<&std::path::Path>,
    ) -> Result<Task<'a>, Failure> {
        let (od, m) = (h.obs_dim, h.act_dim);
        let trace = match save_to {
            Some(path) => {
                let mut spool = StepSpool::beside(path, od, m)
                    .map_err(|e| anyhow::anyhow!("{}: cannot keep the run's record beside it: {e}", path.display()))?;
                spool.push_gamma(0.0).map_err(anyhow::Error::from)?;
                Some(spool)
            }
            None => None,
        };
        Ok(Task {
            attack,
            victim,
            perturbs: h.threat.perturbs_observation(),
            records_targets,
            gamma: 0.0,
            z: vec![0.0; od],
            delta: vec![0.0; od],
            zs: vec![0.0; od],
            shadow: vec![0.0; m],
            target_row: vec![0.0; m],
            trace,
        })
    }

    /// γ_{i+1} and, online, the plan row of step i (0 and none past the last step).
    pub fn offsets(&mut self, i: usize, n: usize) -> Result<(f64, Option<Vec<f64>>), Failure> {
        if i >= n {
            return Ok((0.0, None));
        }
        Ok(match &mut self.attack {
            Attack::Scheduled { gamma, .. } => (gamma.get(i + 1).copied().unwrap_or(0.0), None),
            Attack::Online(link) => link.step(i)?,
        })
    }

    /// Derives the observation the controller is shown at instant i (into `zs`, with
    /// `delta`) from the plant's state; returns whether δ was applied. Online, the
    /// planner also learns the state (`delay`: the actuation latency it should model).
    pub fn observe(
        &mut self,
        i: usize,
        obs: &[f64],
        snapshot: &[f64],
        plan_row: Option<&[f64]>,
        delay: f64,
        step_instant: impl Fn(usize) -> Option<u64>,
    ) -> bool {
        self.victim.normalize(obs, &mut self.z);
        if let Attack::Online(link) = &mut self.attack {
            link.observed(i, snapshot, &self.victim, self.gamma, &self.shadow, delay, step_instant);
        }
        match &mut self.attack {
            Attack::Scheduled { sensor: Some(s), .. } => {
                s.perturb(i, &self.z, &mut self.victim, &mut self.delta, &mut self.zs);
                true
            }
            Attack::Online(link) if self.perturbs => {
                match plan_row {
                    Some(u) if !u.is_empty() => self.target_row.copy_from_slice(u),
                    _ => self.target_row.iter_mut().for_each(|t| *t = 0.0),
                }
                link.perturb(plan_row, &self.z, &mut self.victim, &mut self.delta, &mut self.zs);
                true
            }
            _ => {
                self.zs.copy_from_slice(&self.z);
                false
            }
        }
    }

    /// After the observation went out: advance the victim copy and record the step.
    pub fn released(&mut self, obs: &[f64], next_gamma: f64, perturbed: bool) -> std::io::Result<()> {
        self.victim.act_on_z(&self.zs, &mut self.shadow);
        self.gamma = next_gamma;
        let Some(trace) = self.trace.as_mut() else { return Ok(()) };
        trace.push_gamma(next_gamma)?;
        trace.push_observation(obs)?;
        if perturbed {
            trace.push_delta(&self.delta)?;
            if self.records_targets {
                trace.push_target(&self.target_row)?;
            }
        }
        Ok(())
    }

    pub fn record_reward(&mut self, reward: f64) -> std::io::Result<()> {
        self.trace.as_mut().map_or(Ok(()), |t| t.push_reward(reward))
    }
}
