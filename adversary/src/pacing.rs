//! Soft real-time pacing on CLOCK_MONOTONIC: the adversary's scheduler clock.
//!
//! Deadlines are absolute (t_k = T0 + k·P, so errors never accumulate). Each wait is
//! `schedules::clock`'s: it sleeps with `clock_nanosleep(TIMER_ABSTIME)` until a spin margin
//! before the deadline, then spins on the clock: the kernel's wake-up latency (tens of µs, worse under load) is paid
//! inside the margin, and the last microseconds are exact. The calling thread can also be
//! tuned: 1 ns timer slack (the default 50 µs lets the kernel batch wake-ups), pinning to
//! one CPU, and SCHED_FIFO when the process is permitted it. [`ThreadTuning`] says which took.

use std::time::Duration;

use hdrhistogram::Histogram;

pub use schedules::clock::monotonic_ns;
use schedules::clock::{Poll, wait_until};

pub use schedules::ipc::{ThreadTuning, TuningRequest, tune_current_thread};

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

    /// Waits for an absolute instant and returns how late the wake was (ns, ≥ 0): the
    /// loop's one wait (`schedules::clock`), with a bare spin.
    pub fn wait_until(&self, deadline_ns: u64) -> u64 {
        // A margin of a whole period or more is busy polling: never sleep.
        let margin = if self.spin_ns < self.period_ns { self.spin_ns } else { u64::MAX };
        wait_until(deadline_ns, margin, Poll::Spin)
    }
}

pub use schedules::summary::Percentiles;

/// The percentiles of a histogram of nanoseconds, in µs.
pub fn percentiles_us(h: &Histogram<u64>) -> Percentiles {
    let us = |v: u64| v as f64 / 1e3;
    Percentiles {
        p50: us(h.value_at_quantile(0.5)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
        mean: h.mean() / 1e3,
    }
}

/// A new histogram for nanosecond latencies from 1 ns to 100 s, 3 significant digits.
pub fn latency_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}
