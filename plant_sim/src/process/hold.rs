//! The plant's side of one instant: the hold of step i integrated with the action that came
//! (or the one held before it), and the state that reports it.

use schedules::clock::process_cpu_ns;
use schedules::ipc::{Action, MAX_ACT, PlantState, StateRequest, pack};
use schedules::timing::{ControlPeriod, Integration};

use crate::{AnyPlant, Plant, StepOutcome};

/// The action in force.
#[derive(Clone, Copy)]
pub(crate) struct Held {
    pub(crate) action: [f64; MAX_ACT],
}

/// What the hold of step i produced, reported with state i + 1.
#[derive(Clone, Copy)]
pub(crate) struct StepReport {
    pub(crate) outcome: StepOutcome,
    pub(crate) missed: bool,
    pub(crate) hop_ns: u64,
    pub(crate) actuation_error_ns: u64,
    pub(crate) observation_hop_ns: u64,
    pub(crate) action_hop_ns: u64,
    pub(crate) controller_compute_ns: u64,
    pub(crate) controller_cpu_ns: u64,
}

impl StepReport {
    pub(crate) fn none() -> StepReport {
        StepReport {
            outcome: StepOutcome { reward: 0.0, terminated: false },
            missed: false,
            hop_ns: u64::MAX,
            actuation_error_ns: u64::MAX,
            observation_hop_ns: u64::MAX,
            action_hop_ns: u64::MAX,
            controller_compute_ns: u64::MAX,
            controller_cpu_ns: 0,
        }
    }
}

/// The plant's side of the loop: the simulator and what it must remember between instants.
pub(crate) struct Loop {
    pub(crate) plant: AnyPlant,
    pub(crate) mode: Integration,
    pub(crate) period: ControlPeriod,
    pub(crate) faithful: bool,
    pub(crate) speed: f64,
    pub(crate) obs: Vec<f64>,
    pub(crate) snapshot: crate::Snapshot,
    pub(crate) held: Option<Held>,
    pub(crate) controller_cpu_ns: u64,
}

impl Loop {
    pub(crate) fn new(
        plant: AnyPlant,
        mode: Integration,
        period: ControlPeriod,
        faithful: bool,
        speed: f64,
        snapshot: crate::Snapshot,
    ) -> Loop {
        let obs = vec![0.0; plant.obs_dim()];
        Loop { plant, mode, period, faithful, speed, obs, snapshot, held: None, controller_cpu_ns: 0 }
    }

    /// Integrates the hold of step i (γ_i of `request`, the request of instant i, →
    /// `gamma_next`) with `fresh` (action i and its arrival time) or, when it did not come,
    /// the action held before it.
    pub(crate) fn hold(
        &mut self,
        request: &StateRequest,
        gamma_next: f64,
        fresh: Option<(Action, u64)>,
        late: bool,
    ) -> StepReport {
        let i = request.seq as usize;
        let m = self.plant.act_dim();
        let mut report = StepReport::none();
        report.controller_cpu_ns = self.controller_cpu_ns;
        let d = self.period.hold_duration(request.gamma, gamma_next);
        let previous = self.held;
        let current = match fresh {
            Some((a, arrival)) => {
                report.hop_ns = arrival.saturating_sub(a.release_ns);
                report.action_hop_ns = arrival.saturating_sub(a.sent_ns);
                report.observation_hop_ns = a.observation_hop_ns;
                report.actuation_error_ns =
                    if self.speed > 0.0 { arrival.saturating_sub(request.planned_ns) } else { report.hop_ns };
                self.controller_cpu_ns = a.cpu_ns;
                report.controller_cpu_ns = a.cpu_ns;
                Held { action: a.action }
            }
            None => previous.unwrap_or(Held { action: [0.0; MAX_ACT] }),
        };
        report.missed = fresh.is_none() || late;
        report.outcome = match (self.faithful, previous, fresh) {
            (true, Some(prev), Some((_, arrival_ns))) => {
                // Action i takes effect at its arrival: hold action i − 1 until then.
                let planned = self.period.actuation_instant(i, request.gamma);
                let arrival = arrival_ns.saturating_sub(request.t0_ns) as f64 * 1e-9 * self.speed;
                let d1 = (arrival - planned).clamp(0.0, d);
                let a = self.plant.step(&prev.action[..m], d1, self.mode);
                let b = self.plant.step(&current.action[..m], d - d1, self.mode);
                let r = if d > 0.0 { (a.reward * d1 + b.reward * (d - d1)) / d } else { b.reward };
                StepOutcome { reward: r, terminated: a.terminated || b.terminated }
            }
            _ => self.plant.step(&current.action[..m], d, self.mode),
        };
        self.held = Some(current);
        report
    }

    pub(crate) fn state(&mut self, seq: u64, report: &StepReport, request_hop_ns: u64) -> PlantState {
        self.plant.observe(&mut self.obs);
        self.plant.save(&mut self.snapshot);
        let snap = self.snapshot.as_slice();
        PlantState {
            seq,
            t_sim: self.plant.time(),
            reward: report.outcome.reward,
            terminated: report.outcome.terminated as u8,
            missed: report.missed as u8,
            obs_len: self.obs.len() as u32,
            obs: pack(&self.obs),
            sent_ns: 0,
            lateness_ns: 0,
            hop_ns: report.hop_ns,
            actuation_error_ns: report.actuation_error_ns,
            request_hop_ns,
            observation_hop_ns: report.observation_hop_ns,
            action_hop_ns: report.action_hop_ns,
            controller_compute_ns: report.controller_compute_ns,
            plant_cpu_ns: process_cpu_ns(),
            controller_cpu_ns: report.controller_cpu_ns,
            snapshot_len: snap.len() as u32,
            snapshot: pack(snap),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EnvId;

    const HOPPER_ACTION: [f64; 3] = [0.3, -0.2, 0.5];
    const OTHER_ACTION: [f64; 3] = [-0.4, 0.6, -0.1];

    fn hopper() -> AnyPlant {
        let mut plant = AnyPlant::new(EnvId::HopperV4).unwrap();
        plant.reset_from_seed(7);
        plant
    }

    fn plant_loop(faithful: bool, speed: f64) -> Loop {
        let plant = hopper();
        let (period, snapshot) = (plant.period(), plant.new_snapshot());
        Loop::new(plant, Integration::Exact, period, faithful, speed, snapshot)
    }

    fn action(seq: u64, a: &[f64; 3], release_ns: u64) -> Action {
        let mut action = [0.0; MAX_ACT];
        action[..3].copy_from_slice(a);
        Action {
            seq,
            act_len: 3,
            action,
            release_ns,
            sent_ns: release_ns + 40_000,
            observation_hop_ns: 5_000,
            cpu_ns: 77,
        }
    }

    fn request(seq: u64, gamma: f64, planned_ns: u64) -> StateRequest {
        StateRequest { seq, gamma, t0_ns: 1_000_000_000, planned_ns, sent_ns: 0, stop: 0 }
    }

    #[test]
    fn an_ideal_hold_is_the_plants_own_step_and_reports_the_actions_hops() {
        let mut lp = plant_loop(false, 0.0);
        let mut twin = hopper();
        let report = lp.hold(&request(0, 0.0, 0), 0.0, Some((action(0, &HOPPER_ACTION, 100), 60_100)), false);
        let expected = twin.step(&HOPPER_ACTION, twin.period().dt(), Integration::Exact);
        assert_eq!(report.outcome.reward.to_bits(), expected.reward.to_bits());
        assert!(!report.missed);
        assert_eq!((report.hop_ns, report.action_hop_ns, report.observation_hop_ns), (60_000, 20_000, 5_000));
        assert_eq!(report.actuation_error_ns, 60_000, "in lockstep the error is the hop");
        assert_eq!(report.controller_cpu_ns, 77);
    }

    #[test]
    fn a_missing_action_holds_the_one_before_and_is_a_miss() {
        let mut lp = plant_loop(false, 0.0);
        let mut twin = hopper();
        let dt = twin.period().dt();
        lp.hold(&request(0, 0.0, 0), 0.0, Some((action(0, &HOPPER_ACTION, 100), 200)), false);
        let report = lp.hold(&request(1, 0.0, 0), 0.0, None, false);
        twin.step(&HOPPER_ACTION, dt, Integration::Exact);
        let held = twin.step(&HOPPER_ACTION, dt, Integration::Exact);
        assert_eq!(report.outcome.reward.to_bits(), held.reward.to_bits());
        assert!(report.missed);
        assert_eq!((report.hop_ns, report.actuation_error_ns), (u64::MAX, u64::MAX), "nothing arrived to measure");
        assert_eq!(report.controller_cpu_ns, 77, "the controller's clock as last reported");
        // A late action is applied but still counted as a miss.
        let late = lp.hold(&request(2, 0.0, 0), 0.0, Some((action(2, &OTHER_ACTION, 0), 10)), true);
        assert!(late.missed);
    }

    #[test]
    fn a_faithful_hold_applies_the_action_at_its_arrival() {
        let mut lp = plant_loop(true, 1.0);
        let mut twin = hopper();
        let dt = twin.period().dt(); // 8 ms
        let t0 = 1_000_000_000;
        lp.hold(&request(0, 0.0, t0), 0.0, Some((action(0, &HOPPER_ACTION, t0), t0)), false);
        twin.step(&HOPPER_ACTION, dt, Integration::Exact);
        // Action 1 was due at t_1 = 8 ms and arrived at 11 ms: action 0 held 3 ms more.
        let (planned, arrival) = (t0 + 8_000_000, t0 + 11_000_000);
        let report =
            lp.hold(&request(1, 0.0, planned), 0.0, Some((action(1, &OTHER_ACTION, planned - 50_000), arrival)), false);
        let a = twin.step(&HOPPER_ACTION, 0.003, Integration::Exact);
        let b = twin.step(&OTHER_ACTION, dt - 0.003, Integration::Exact);
        let weighted = (a.reward * 0.003 + b.reward * (dt - 0.003)) / dt;
        assert!((report.outcome.reward - weighted).abs() < 1e-9, "{} vs {weighted}", report.outcome.reward);
        assert_eq!(report.actuation_error_ns, 3_000_000);
        let (mut x, mut y) = (vec![0.0; 11], vec![0.0; 11]);
        lp.plant.observe(&mut x);
        twin.observe(&mut y);
        for (p, q) in x.iter().zip(&y) {
            assert!((p - q).abs() < 1e-9, "the plant is where the split hold puts it: {x:?} vs {y:?}");
        }
    }
}
