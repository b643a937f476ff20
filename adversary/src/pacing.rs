//! Soft real-time pacing on CLOCK_MONOTONIC: the adversary's scheduler clock.
//!
//! Deadlines are absolute (t_k = T0 + k·P, so errors never accumulate). Each wait sleeps
//! with `clock_nanosleep(TIMER_ABSTIME)` until a spin margin before the deadline, then
//! spins on the clock: the kernel's wake-up latency (tens of µs, worse under load) is paid
//! inside the margin, and the last microseconds are exact. The calling thread can also be
//! tuned: 1 ns timer slack (the default 50 µs lets the kernel batch wake-ups), pinning to
//! one CPU, and SCHED_FIFO when the process is permitted it. [`Tuning`] says which took.

use std::time::Duration;

use hdrhistogram::Histogram;
use serde::Serialize;

/// Nanoseconds on CLOCK_MONOTONIC (the clock `std::time::Instant` uses on Linux).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid timespec to write into.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reads `deadline_ns` (returns at once if it has passed).
fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a valid absolute timespec; EINTR just ends the sleep early (the spin covers it).
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
}

/// How the calling thread should be tuned for pacing.
#[derive(Debug, Clone, Copy)]
pub struct TuningRequest {
    /// Sleep until this long before each deadline, then spin.
    pub spin: Duration,
    pub timer_slack_ns: Option<u64>,
    /// Pin to this CPU.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority (1–99), if the process may use it.
    pub fifo_priority: Option<i32>,
}

impl Default for TuningRequest {
    fn default() -> Self {
        TuningRequest { spin: Duration::from_micros(100), timer_slack_ns: Some(1), cpu: None, fifo_priority: Some(50) }
    }
}

/// What [`tune_current_thread`] managed to apply.
#[derive(Debug, Clone, Serialize)]
pub struct Tuning {
    pub spin_us: f64,
    pub timer_slack_ns: Option<u64>,
    pub cpu: Option<usize>,
    pub fifo_priority: Option<i32>,
    /// Requests the kernel refused, with its reason.
    pub refused: Vec<String>,
}

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies what it can of `request` to the calling thread; refusals are reported, not fatal
/// (an unprivileged user cannot have SCHED_FIFO).
pub fn tune_current_thread(request: &TuningRequest) -> Tuning {
    let mut t = Tuning {
        spin_us: request.spin.as_secs_f64() * 1e6,
        timer_slack_ns: None,
        cpu: None,
        fifo_priority: None,
        refused: vec![],
    };
    if let Some(ns) = request.timer_slack_ns {
        // SAFETY: PR_SET_TIMERSLACK takes an unsigned long and touches only this thread.
        if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) } == 0 {
            t.timer_slack_ns = Some(ns);
        } else {
            t.refused.push(format!("timer slack {ns} ns: {}", os_error()));
        }
    }
    if let Some(cpu) = request.cpu {
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET stays within it for cpu < 1024.
        let ok = cpu < 1024
            && unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
            };
        if ok {
            t.cpu = Some(cpu);
        } else {
            t.refused.push(format!("affinity to CPU {cpu}: {}", os_error()));
        }
    }
    if let Some(priority) = request.fifo_priority {
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: a valid sched_param for the calling thread (pid 0).
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            t.fifo_priority = Some(priority);
        } else {
            t.refused.push(format!("SCHED_FIFO priority {priority}: {}", os_error()));
        }
    }
    t
}

/// Absolute-deadline periodic waits.
#[derive(Debug)]
pub struct Pacer {
    start_ns: u64,
    period_ns: u64,
    spin_ns: u64,
}

impl Pacer {
    /// Deadlines start one period from now.
    pub fn new(period: Duration, spin: Duration) -> Pacer {
        Pacer { start_ns: monotonic_ns(), period_ns: period.as_nanos() as u64, spin_ns: spin.as_nanos() as u64 }
    }

    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// The deadline of period `k` (k ≥ 1), ns on CLOCK_MONOTONIC.
    pub fn deadline_ns(&self, k: u64) -> u64 {
        self.start_ns + k * self.period_ns
    }

    /// Waits for an absolute instant and returns how late the wake was (ns, ≥ 0).
    pub fn wait_until(&self, deadline_ns: u64) -> u64 {
        if deadline_ns > self.spin_ns {
            sleep_until(deadline_ns - self.spin_ns);
        }
        loop {
            let now = monotonic_ns();
            if now >= deadline_ns {
                return now - deadline_ns;
            }
            std::hint::spin_loop();
        }
    }
}

/// Percentiles of a latency histogram, in µs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub mean: f64,
}

impl Percentiles {
    /// From a histogram of nanoseconds.
    pub fn of_ns(h: &Histogram<u64>) -> Percentiles {
        let us = |v: u64| v as f64 / 1e3;
        Percentiles {
            p50: us(h.value_at_quantile(0.5)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            mean: h.mean() / 1e3,
        }
    }
}

/// A new histogram for nanosecond latencies from 1 ns to 100 s, 3 significant digits.
pub fn latency_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// What `zo timing` reports.
#[derive(Debug, Clone, Serialize)]
pub struct TimingStudy {
    pub period_us: f64,
    pub periods: u64,
    pub lateness_us: Percentiles,
    /// Periods whose wake came a full period or more after their deadline.
    pub misses: u64,
    pub tuning: Tuning,
    pub wall_s: f64,
    /// Lateness histogram as (upper bound µs, count) buckets, for plots.
    #[serde(skip)]
    pub buckets: Vec<(f64, u64)>,
}

/// Measures how precisely this machine realizes `periods` deadlines `period` apart on the
/// calling thread (tuned as `request` says). `progress(k)` is called every 1000 periods.
pub fn timing_study(
    period: Duration,
    periods: u64,
    request: &TuningRequest,
    mut progress: impl FnMut(u64),
) -> TimingStudy {
    let tuning = tune_current_thread(request);
    let mut hist = latency_histogram();
    let pacer = Pacer::new(period, request.spin);
    let period_ns = period.as_nanos() as u64;
    let mut misses = 0;
    for k in 1..=periods {
        let late = pacer.wait_until(pacer.deadline_ns(k));
        hist.saturating_record(late.max(1));
        if late >= period_ns {
            misses += 1;
        }
        if k % 1000 == 0 {
            progress(k);
        }
    }
    let wall_s = (monotonic_ns() - pacer.start_ns()) as f64 / 1e9;
    let step = (hist.max() / 60).max(100);
    let buckets =
        hist.iter_linear(step).map(|v| (v.value_iterated_to() as f64 / 1e3, v.count_since_last_iteration())).collect();
    TimingStudy {
        period_us: period.as_secs_f64() * 1e6,
        periods,
        lateness_us: Percentiles::of_ns(&hist),
        misses,
        tuning,
        wall_s,
        buckets,
    }
}
