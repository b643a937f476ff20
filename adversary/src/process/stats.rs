//! The run's timing statistics (hdrhistogram, per hop and end to end) and its summary.

use hdrhistogram::Histogram;
use schedules::clock::monotonic_ns;
use schedules::ipc::PlantState;
use schedules::schedule::Schedule;
use schedules::summary::{BusyFraction, HopPercentiles, OnlineReport, RunSummary};

use super::Args;
use crate::pacing::{Percentiles, latency_histogram};

/// The timing statistics of a run.
pub struct Stats {
    pub(crate) lateness: Histogram<u64>,
    /// Every single hop of the loop (request, state, observation, action).
    pub(crate) hop: Histogram<u64>,
    pub(crate) per_hop: [Histogram<u64>; 4],
    /// Observation release → action at the plant.
    pub(crate) chain: Histogram<u64>,
    /// The controller's compute per action (observation arrival → action sent).
    pub(crate) compute: Histogram<u64>,
    pub(crate) actuation: Histogram<u64>,
    pub(crate) misses: u64,
    /// Held actions the timing attack left no time to arrive (its instant came sooner after
    /// the observation's release than the loop's fastest observation → plant chain so far):
    /// counted apart from `misses`, which are the loop's own lateness.
    pub(crate) unreachable: u64,
    /// CPU time of the plant and the controller over the run (their clocks at the first
    /// report are the baseline, so start-up does not count). The controller's first report
    /// comes with its first action, which may be late or missing: its baseline and its wall
    /// time start there, not at state 2.
    pub(crate) plant_cpu_ns: u64,
    pub(crate) controller_cpu_ns: u64,
    pub(crate) plant_base: Option<u64>,
    pub(crate) wall_base_ns: u64,
    pub(crate) controller_base: Option<(u64, u64)>,
}

impl Stats {
    pub fn new() -> Stats {
        Stats {
            lateness: latency_histogram(),
            hop: latency_histogram(),
            per_hop: [latency_histogram(), latency_histogram(), latency_histogram(), latency_histogram()],
            chain: latency_histogram(),
            compute: latency_histogram(),
            actuation: latency_histogram(),
            misses: 0,
            unreachable: 0,
            plant_cpu_ns: 0,
            controller_cpu_ns: 0,
            plant_base: None,
            wall_base_ns: 0,
            controller_base: None,
        }
    }

    fn hop(&mut self, which: usize, ns: u64) {
        if ns != u64::MAX {
            self.hop.saturating_record(ns.max(1));
            self.per_hop[which].saturating_record(ns.max(1));
        }
    }

    /// `window_ns`: the wall time action `s.seq − 1` had, from its observation's release to
    /// the instant it was due at the plant (0 when the instant came first); `shortened`:
    /// the timing attack moved that instant closer than the nominal period.
    pub fn record(&mut self, s: &PlantState, state_hop_ns: u64, window_ns: u64, shortened: bool) {
        self.hop(0, s.request_hop_ns);
        self.hop(1, state_hop_ns);
        // The controller's clock first arrives with state 2 at the earliest (it reports its
        // previous action's), and only once an action has arrived (0 until then).
        if s.seq == 2 {
            self.plant_base = Some(s.plant_cpu_ns);
            self.wall_base_ns = monotonic_ns();
        }
        if s.seq >= 2 && self.controller_base.is_none() && s.controller_cpu_ns > 0 {
            self.controller_base = Some((s.controller_cpu_ns, monotonic_ns()));
        }
        if let Some(p) = self.plant_base {
            self.plant_cpu_ns = s.plant_cpu_ns.saturating_sub(p);
        }
        if let Some((c, _)) = self.controller_base {
            self.controller_cpu_ns = s.controller_cpu_ns.saturating_sub(c);
        }
        if s.seq > 0 {
            if s.missed != 0 {
                let fastest = if !self.chain.is_empty() { self.chain.min() } else { 1 };
                // A controller slower than the nominal period misses on its own: only an
                // instant the attack moved in counts as the attack's.
                if shortened && window_ns < fastest {
                    self.unreachable += 1;
                } else {
                    self.misses += 1;
                }
            }
            self.hop(2, s.observation_hop_ns);
            self.hop(3, s.action_hop_ns);
            if s.controller_compute_ns != u64::MAX {
                self.compute.saturating_record(s.controller_compute_ns.max(1));
            }
            if s.hop_ns != u64::MAX {
                self.chain.saturating_record(s.hop_ns.max(1));
                self.actuation.saturating_record(s.actuation_error_ns.max(1));
            }
        }
    }
}

impl Stats {
    /// CPU time over wall time: the adversary's over the whole run (`cpu`: its loop thread's
    /// and its process's), the plant's and the controller's from their first report to `now`
    /// (none for a peer that never reported).
    pub fn busy_fraction(&self, cpu: (u64, u64), wall_ns: u64, now: u64) -> BusyFraction {
        let busy = |ns: u64| ns as f64 / wall_ns as f64;
        let busy_since = |ns: u64, since: u64| (since > 0).then(|| ns as f64 / now.saturating_sub(since).max(1) as f64);
        BusyFraction {
            adversary_loop: busy(cpu.0),
            adversary_process: busy(cpu.1),
            plant: busy_since(self.plant_cpu_ns, self.wall_base_ns),
            controller: self.controller_base.and_then(|(_, since)| busy_since(self.controller_cpu_ns, since)),
        }
    }
}

fn percentiles(h: &Histogram<u64>) -> Option<Percentiles> {
    (!h.is_empty()).then(|| crate::pacing::percentiles_us(h))
}

/// What the loop itself measured, besides the timing statistics.
pub struct RunTotals {
    pub total: f64,
    pub steps: usize,
    pub terminated: bool,
    pub wall_ns: u64,
    /// CPU time of the loop's thread and of the whole process.
    pub cpu: (u64, u64),
}

/// The run's one-line JSON report (the summary `zo replay` prints and checks).
pub fn summary(
    args: &Args,
    schedule: &Schedule,
    wait: schedules::ipc::WaitStrategy,
    run: &RunTotals,
    stats: &Stats,
    online: Option<OnlineReport>,
    tuning: schedules::summary::ThreadTuning,
) -> RunSummary {
    let h = &schedule.header;
    let (total, steps, terminated, wall_ns, cpu) = (run.total, run.steps, run.terminated, run.wall_ns, run.cpu);
    let offline = schedule.summary.total_reward;
    let mode = if args.learned.is_some() { "learned" } else { args.mode.as_str() };
    RunSummary {
        env: h.env.clone(),
        mode: mode.into(),
        speed: args.speed,
        wait: wait.name().into(),
        total_reward: total,
        offline_reward: offline,
        bit_identical: total.to_bits() == offline.to_bits(),
        steps,
        terminated,
        deadline_misses: stats.misses,
        unreachable_instants: stats.unreachable,
        publish_lateness_us: percentiles(&stats.lateness),
        hop_latency_us: percentiles(&stats.hop),
        hops_us: HopPercentiles {
            request: percentiles(&stats.per_hop[0]),
            state: percentiles(&stats.per_hop[1]),
            observation: percentiles(&stats.per_hop[2]),
            action: percentiles(&stats.per_hop[3]),
        },
        chain_us: percentiles(&stats.chain),
        controller_compute_us: percentiles(&stats.compute),
        actuation_error_us: percentiles(&stats.actuation),
        busy_fraction: stats.busy_fraction(cpu, wall_ns, monotonic_ns()),
        wall_s: wall_ns as f64 / 1e9,
        online,
        tuning,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// State `seq` as the plant reports it: every hop measured, nothing missed.
    fn state(seq: u64) -> PlantState {
        // SAFETY: PlantState is plain old data (repr(C) numbers and arrays): all zeros is a value.
        let mut s: PlantState = unsafe { std::mem::zeroed() };
        s.seq = seq;
        (s.request_hop_ns, s.observation_hop_ns, s.action_hop_ns) = (1_000, 2_000, 3_000);
        (s.hop_ns, s.actuation_error_ns, s.controller_compute_ns) = (50_000, 20_000, 10_000);
        s
    }

    fn missed(seq: u64) -> PlantState {
        PlantState { missed: 1, ..state(seq) }
    }

    #[test]
    fn a_miss_is_the_attacks_only_when_it_moved_the_instant_inside_the_fastest_chain() {
        let mut stats = Stats::new();
        stats.record(&state(0), 500, 0, false);
        stats.record(&state(1), 500, 8_000_000, false);
        // At the nominal instant: the loop's own lateness.
        stats.record(&missed(2), 500, 8_000_000, false);
        // Moved in, but with more time than the fastest chain (50 µs) took: still the loop's.
        stats.record(&missed(3), 500, 60_000, true);
        // Moved in closer than any action ever arrived: the attack left no time.
        stats.record(&missed(4), 500, 30_000, true);
        assert_eq!((stats.misses, stats.unreachable), (2, 1));
        // State 0 reports no action; states 1..=4 one each.
        assert_eq!((stats.chain.len(), stats.actuation.len(), stats.compute.len()), (4, 4, 4));
        assert_eq!(stats.hop.len(), 2 + 4 * 4, "request and state hops of every state, all four of the others");
        let unmeasured = PlantState { hop_ns: u64::MAX, controller_compute_ns: u64::MAX, ..missed(5) };
        stats.record(&unmeasured, 500, 8_000_000, false);
        assert_eq!(
            (stats.chain.len(), stats.compute.len(), stats.misses),
            (4, 4, 3),
            "a lost action is a miss, no hop"
        );
    }

    #[test]
    fn the_controllers_busy_share_starts_with_its_first_report_not_with_state_two() {
        let mut stats = Stats::new();
        let at = |seq: u64, controller_cpu_ns: u64| PlantState {
            plant_cpu_ns: 1_000_000 * seq,
            controller_cpu_ns,
            ..state(seq)
        };
        // The first actions never came: the controller reports nothing until state 4.
        for seq in 0..4 {
            stats.record(&at(seq, 0), 500, 0, false);
        }
        assert!(stats.controller_base.is_none());
        let none = stats.busy_fraction((0, 0), 1, monotonic_ns());
        assert_eq!(none.controller, None, "no report, no share (not a share of the whole run)");
        stats.record(&at(4, 7_000_000), 500, 0, false);
        stats.record(&at(5, 9_000_000), 500, 0, false);
        assert_eq!(stats.controller_cpu_ns, 2_000_000, "counted from its first report");
        assert_eq!(stats.plant_cpu_ns, 3_000_000, "counted from state 2");
        let (_, since) = stats.controller_base.unwrap();
        let share = stats.busy_fraction((4, 6), 8, since + 4_000_000);
        assert_eq!(share.controller, Some(0.5));
        assert_eq!((share.adversary_loop, share.adversary_process), (0.5, 0.75));
    }
}
