//! Wait strategies measured side by side. The host preempts this VM's vCPUs for
//! milliseconds at a time, so one strategy measured after another mixes the strategy with
//! the moment it ran. Here every strategy runs in short blocks, in turn (round-robin, the
//! starting strategy rotating each round), so the machine's noise falls on all of them
//! alike. Each strategy has its own thread, tuned once (timer slack, SCHED_FIFO, pinning);
//! an external program (cyclictest) can take its turn in the rotation too.

use std::fmt;
use std::str::FromStr;
use std::sync::mpsc;
use std::time::Duration;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use schedules::clock::thread_cpu_ns;

use crate::pacing::{
    Pacer, Percentiles, ThreadTuning, TuningRequest, latency_histogram, monotonic_ns, tune_current_thread,
};

/// How a periodic thread waits for its next deadline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wait {
    /// `clock_nanosleep` to the deadline itself: the kernel's wake-up latency is all paid late.
    Sleep,
    /// Sleep until this margin before the deadline, then spin on the clock.
    Spin(Duration),
    /// Never sleep: spin on the clock the whole period (one CPU fully busy).
    Busy,
}

impl Wait {
    fn spin(self, period: Duration) -> Duration {
        match self {
            Wait::Sleep => Duration::ZERO,
            Wait::Spin(margin) => margin,
            Wait::Busy => period,
        }
    }
}

impl fmt::Display for Wait {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Wait::Sleep => f.write_str("sleep"),
            Wait::Spin(m) => write!(f, "spin:{}", m.as_secs_f64() * 1e6),
            Wait::Busy => f.write_str("busy"),
        }
    }
}

impl FromStr for Wait {
    type Err = String;

    fn from_str(s: &str) -> Result<Wait, String> {
        match s {
            "sleep" => Ok(Wait::Sleep),
            "busy" => Ok(Wait::Busy),
            _ => {
                let us = s
                    .strip_prefix("spin:")
                    .ok_or_else(|| format!("'{s}': a wait is sleep, spin:MICROSECONDS or busy"))?;
                match us.parse::<f64>() {
                    Ok(v) if v.is_finite() && v > 0.0 => Ok(Wait::Spin(Duration::from_secs_f64(v * 1e-6))),
                    _ => Err(format!("'{s}': the spin margin must be a positive number of microseconds")),
                }
            }
        }
    }
}

/// A wait with the thread's scheduling: SCHED_FIFO or not, pinned to a CPU or not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strategy {
    pub wait: Wait,
    pub fifo: bool,
    pub cpu: Option<usize>,
}

impl Strategy {
    /// A name without spaces or commas (an HdrHistogram log tag): `spin100us-fifo-cpu1`.
    pub fn label(&self) -> String {
        let mut s = match self.wait {
            Wait::Spin(m) => format!("spin{}us", m.as_secs_f64() * 1e6),
            w => w.to_string(),
        };
        if self.fifo {
            s += "-fifo";
        }
        if let Some(c) = self.cpu {
            s += &format!("-cpu{c}");
        }
        s
    }

    fn request(&self, period: Duration) -> TuningRequest {
        TuningRequest {
            spin: self.wait.spin(period),
            timer_slack_ns: Some(1),
            cpu: self.cpu,
            fifo_priority: self.fifo.then_some(50),
        }
    }
}

/// A turn in the rotation run by something other than our own waits (cyclictest):
/// given a number of periods, it returns their lateness in ns, or why it could not.
pub type External = Box<dyn FnMut(u64) -> Result<Histogram<u64>, String> + Send>;

/// One block of one entry, as it happened.
#[derive(Debug)]
pub struct Block {
    pub entry: usize,
    /// CLOCK_MONOTONIC ns at the block's start and its length.
    pub start_ns: u64,
    pub wall_ns: u64,
    pub lateness_ns: Histogram<u64>,
}

/// What one strategy (or external reference) did over all its blocks.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EntryResult {
    pub label: String,
    pub periods: u64,
    pub lateness_us: Percentiles,
    /// Wakes a full period or more after their deadline.
    pub misses: u64,
    /// The waiting thread's CPU time over its blocks' wall time (None: an external program).
    pub cpu_busy: Option<f64>,
    /// What the kernel granted (None: an external program).
    pub tuning: Option<ThreadTuning>,
    /// Kept for the plot and the interval log; a report read back has an empty one.
    #[serde(skip, default = "latency_histogram")]
    pub lateness_ns: Histogram<u64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    pub period_us: f64,
    pub block: u64,
    pub rounds: u64,
    pub wall_s: f64,
    pub entries: Vec<EntryResult>,
}

struct Turn {
    periods: u64,
}

struct Done {
    start_ns: u64,
    wall_ns: u64,
    cpu_ns: u64,
    lateness_ns: Histogram<u64>,
}

/// A thread that runs one strategy's blocks when told to.
fn spawn_waiter(
    strategy: Strategy,
    period: Duration,
) -> (mpsc::Sender<Turn>, mpsc::Receiver<Done>, mpsc::Receiver<ThreadTuning>, std::thread::JoinHandle<()>) {
    let (turn_tx, turn_rx) = mpsc::channel::<Turn>();
    let (done_tx, done_rx) = mpsc::channel::<Done>();
    let (tuning_tx, tuning_rx) = mpsc::channel::<ThreadTuning>();
    let handle = std::thread::spawn(move || {
        let request = strategy.request(period);
        let _ = tuning_tx.send(tune_current_thread(&request));
        while let Ok(turn) = turn_rx.recv() {
            let mut lateness_ns = latency_histogram();
            let cpu0 = thread_cpu_ns();
            let pacer = Pacer::new(period, request.spin);
            for k in 1..=turn.periods {
                let late = pacer.wait_until(pacer.deadline_ns(k));
                lateness_ns.saturating_record(late.max(1));
            }
            let wall_ns = monotonic_ns() - pacer.start_ns();
            let done = Done { start_ns: pacer.start_ns(), wall_ns, cpu_ns: thread_cpu_ns() - cpu0, lateness_ns };
            if done_tx.send(done).is_err() {
                return;
            }
        }
    });
    (turn_tx, done_rx, tuning_rx, handle)
}

/// Runs `rounds` rounds of `block` periods for every strategy and external, interleaved;
/// `on_block` sees every block as it ends (for an interval log and progress).
pub fn compare(
    period: Duration,
    block: u64,
    rounds: u64,
    strategies: &[Strategy],
    mut externals: Vec<(String, External)>,
    mut on_block: impl FnMut(&Block, &str),
) -> Result<Comparison, String> {
    let period_ns = period.as_nanos() as u64;
    let mut waiters = vec![];
    let mut entries: Vec<EntryResult> = vec![];
    for s in strategies {
        let (turn, done, tuning, handle) = spawn_waiter(*s, period);
        let tuning = tuning.recv().map_err(|_| format!("{}: the waiting thread ended at start", s.label()))?;
        entries.push(EntryResult {
            label: s.label(),
            periods: 0,
            lateness_us: crate::pacing::percentiles_us(&latency_histogram()),
            misses: 0,
            cpu_busy: Some(0.0),
            tuning: Some(tuning),
            lateness_ns: latency_histogram(),
        });
        waiters.push((turn, done, handle, 0u64, 0u64));
    }
    for (label, _) in &externals {
        entries.push(EntryResult {
            label: label.clone(),
            periods: 0,
            lateness_us: crate::pacing::percentiles_us(&latency_histogram()),
            misses: 0,
            cpu_busy: None,
            tuning: None,
            lateness_ns: latency_histogram(),
        });
    }
    let n = entries.len();
    let t0 = monotonic_ns();
    for round in 0..rounds {
        for j in 0..n {
            let entry = (round as usize + j) % n;
            let block_result = if entry < waiters.len() {
                let (turn, done, _, wall, cpu) = &mut waiters[entry];
                turn.send(Turn { periods: block })
                    .map_err(|_| format!("{}: the waiting thread ended", entries[entry].label))?;
                let d = done.recv().map_err(|_| format!("{}: the waiting thread ended", entries[entry].label))?;
                *wall += d.wall_ns;
                *cpu += d.cpu_ns;
                Block { entry, start_ns: d.start_ns, wall_ns: d.wall_ns, lateness_ns: d.lateness_ns }
            } else {
                let (label, run) = &mut externals[entry - waiters.len()];
                let start_ns = monotonic_ns();
                let lateness_ns = run(block).map_err(|e| format!("{label}: {e}"))?;
                Block { entry, start_ns, wall_ns: monotonic_ns() - start_ns, lateness_ns }
            };
            let e = &mut entries[entry];
            e.periods += block_result.lateness_ns.len();
            e.misses += block_result.lateness_ns.count_between(period_ns, u64::MAX);
            e.lateness_ns.add(&block_result.lateness_ns).map_err(|err| format!("{}: {err:?}", e.label))?;
            on_block(&block_result, &e.label);
        }
    }
    let wall_s = (monotonic_ns() - t0) as f64 / 1e9;
    for (k, (turn, _, handle, wall, cpu)) in waiters.into_iter().enumerate() {
        drop(turn);
        let _ = handle.join();
        entries[k].cpu_busy = Some(if wall > 0 { cpu as f64 / wall as f64 } else { 0.0 });
    }
    for e in &mut entries {
        e.lateness_us = crate::pacing::percentiles_us(&e.lateness_ns);
    }
    Ok(Comparison { period_us: period.as_secs_f64() * 1e6, block, rounds, wall_s, entries })
}

/// The lateness at each of `quantiles`, µs: the latency-by-percentile curve.
pub fn percentile_curve(h: &Histogram<u64>, quantiles: &[f64]) -> Vec<(f64, f64)> {
    quantiles.iter().map(|&q| (q, h.value_at_quantile(q) as f64 / 1e3)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_parse_and_print_back() {
        for text in ["sleep", "busy", "spin:100", "spin:2.5"] {
            let w: Wait = text.parse().unwrap();
            assert_eq!(w.to_string(), text);
        }
        for bad in ["spin", "spin:", "spin:-3", "spin:nan", "nap"] {
            assert!(bad.parse::<Wait>().is_err(), "{bad}");
        }
        let s = Strategy { wait: Wait::Spin(Duration::from_micros(50)), fifo: true, cpu: Some(1) };
        assert_eq!(s.label(), "spin50us-fifo-cpu1");
        assert!(!s.label().contains([' ', ',']), "an interval-log tag has no spaces or commas");
    }

    #[test]
    fn every_entry_gets_its_blocks_in_turn() {
        let strategies = [
            Strategy { wait: Wait::Sleep, fifo: false, cpu: None },
            Strategy { wait: Wait::Busy, fifo: false, cpu: None },
        ];
        let mut seen = vec![];
        let external: External = Box::new(|periods| {
            let mut h = latency_histogram();
            h.record_n(1_000, periods).unwrap();
            Ok(h)
        });
        let c = compare(
            Duration::from_micros(200),
            20,
            3,
            &strategies,
            vec![("reference".into(), external)],
            |b, label| seen.push((b.entry, label.to_string(), b.lateness_ns.len())),
        )
        .unwrap();
        // Rotation: round r starts at entry r mod 3.
        let order: Vec<usize> = seen.iter().map(|s| s.0).collect();
        assert_eq!(order, vec![0, 1, 2, 1, 2, 0, 2, 0, 1]);
        assert!(seen.iter().all(|s| s.2 == 20));
        assert_eq!(c.entries.len(), 3);
        for e in &c.entries {
            assert_eq!(e.periods, 60, "{}", e.label);
        }
        assert_eq!(c.entries[2].lateness_us.max, 1.0);
        // Busy polling keeps its CPU busy; sleeping does not.
        let busy = c.entries[1].cpu_busy.unwrap();
        let sleep = c.entries[0].cpu_busy.unwrap();
        assert!(busy > sleep, "busy {busy} vs sleep {sleep}");
    }

    #[test]
    fn an_external_failure_is_an_error_not_a_panic() {
        let external: External = Box::new(|_| Err("not installed".into()));
        let err = compare(Duration::from_micros(200), 5, 1, &[], vec![("cyclictest".into(), external)], |_, _| {})
            .unwrap_err();
        assert_eq!(err, "cyclictest: not installed");
    }
}
