//! The measured-jitter threat: actuation offsets γ drawn from the lateness a real machine
//! produced (a `zo timing` interval log, a cyclictest histogram, a recording's actuation
//! errors, a plain trace), so a controller meets the jitter its system really has rather
//! than a synthetic shape.
//!
//! A lateness of L seconds is an actuation offset γ = k·L: the action applies L late on an
//! absolute clock, whatever the plant's period, and k scales the machine (k = 2: a machine
//! twice as late). Lateness only delays, so a trace of wake-up latencies gives γ in
//! [0, ΔT/2]; a trace that holds early actuations (negative values) gives γ below 0. A value
//! beyond ±ΔT/2 is set to the window's edge and counted ([`Offsets::clamped`]), never
//! silently. γ_0 stays on the grid, as every baseline's does.

use schedules::rng::{Rng, Stream};
use schedules::timing::ControlPeriod;

/// One stretch of a trace: lateness values (ns) with how often each occurred. A block of
/// one sample is an exact point of the trace; a bigger one (an interval of a `zo timing`
/// log) keeps its totals but not the order within it.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    pub values: Vec<(i64, u64)>,
}

impl Block {
    pub fn len(&self) -> u64 {
        self.values.iter().map(|v| v.1).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A measured lateness record: its blocks in the order they were measured.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyTrace {
    /// Where it came from, as a person names it (the file, and the tag within it).
    pub source: String,
    pub blocks: Vec<Block>,
    /// Whether the blocks' order is the order they happened in (false: one histogram,
    /// e.g. cyclictest's, which keeps no order).
    pub ordered: bool,
}

/// How offsets are drawn from a trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// Each γ_i independently from the whole trace's distribution (seeded).
    Iid,
    /// The trace's own sequence, bursts kept: seed s starts at sample s·N (N the episode's
    /// length, wrapping around the trace), so consecutive seeds see consecutive stretches;
    /// within a block whose order was not kept, its samples come in a seeded shuffle.
    Recorded,
}

impl Order {
    pub fn name(self) -> &'static str {
        match self {
            Order::Iid => "iid",
            Order::Recorded => "recorded",
        }
    }
}

/// Why a trace cannot drive a threat.
#[derive(Debug, Clone, PartialEq)]
pub enum TraceError {
    Empty,
    Unordered,
    BadScale(f64),
}

impl std::fmt::Display for TraceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TraceError::Empty => write!(f, "the trace holds no samples"),
            TraceError::Unordered => {
                write!(f, "the trace is one histogram and keeps no order: draw from it with the iid order")
            }
            TraceError::BadScale(k) => write!(f, "scale {k}: a machine's slow-down is a finite number ≥ 0"),
        }
    }
}

impl std::error::Error for TraceError {}

/// The offsets of one episode and how many of them the window cut.
#[derive(Debug, Clone, PartialEq)]
pub struct Offsets {
    pub gamma: Vec<f64>,
    pub clamped: usize,
}

/// A trace ready to draw from: the threat `measured-jitter`.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredJitter {
    trace: LatencyTrace,
    order: Order,
    scale: f64,
    /// Samples before each block, and the total (for the recorded order's walk).
    starts: Vec<u64>,
    total: u64,
    /// Every distinct value, sorted, with the cumulative count up to and including it.
    pooled: Vec<(i64, u64)>,
}

impl MeasuredJitter {
    pub fn new(trace: LatencyTrace, order: Order, scale: f64) -> Result<MeasuredJitter, TraceError> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(TraceError::BadScale(scale));
        }
        if order == Order::Recorded && !trace.ordered {
            return Err(TraceError::Unordered);
        }
        let mut starts = Vec::with_capacity(trace.blocks.len());
        let mut total = 0u64;
        for b in &trace.blocks {
            starts.push(total);
            total = total.saturating_add(b.len());
        }
        if total == 0 {
            return Err(TraceError::Empty);
        }
        let mut values: Vec<(i64, u64)> =
            trace.blocks.iter().flat_map(|b| b.values.iter().copied()).filter(|v| v.1 > 0).collect();
        values.sort_by_key(|v| v.0);
        let mut pooled: Vec<(i64, u64)> = vec![];
        let mut running = 0u64;
        for (v, n) in values {
            running = running.saturating_add(n);
            match pooled.last_mut() {
                Some(last) if last.0 == v => last.1 = running,
                _ => pooled.push((v, running)),
            }
        }
        Ok(MeasuredJitter { trace, order, scale, starts, total, pooled })
    }

    pub fn trace(&self) -> &LatencyTrace {
        &self.trace
    }

    pub fn order(&self) -> Order {
        self.order
    }

    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The same trace and order at another machine slow-down.
    pub fn scaled(&self, scale: f64) -> Result<MeasuredJitter, TraceError> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(TraceError::BadScale(scale));
        }
        Ok(MeasuredJitter { scale, ..self.clone() })
    }

    /// How many samples the trace holds.
    pub fn samples(&self) -> u64 {
        self.total
    }

    /// The largest |lateness| in the trace (s), before scaling.
    pub fn max_abs_s(&self) -> f64 {
        self.pooled.iter().map(|v| v.0.unsigned_abs()).max().unwrap_or(0) as f64 / 1e9
    }

    /// The q-quantile of the trace's lateness (s), before scaling.
    pub fn quantile_s(&self, q: f64) -> f64 {
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).clamp(1, self.total);
        self.pooled.iter().find(|v| v.1 >= rank).map_or(0, |v| v.0) as f64 / 1e9
    }

    /// γ_0..γ_steps for the episode from `seed` on `period`; `paper_tau` returns γ to the
    /// grid at every multiple of τ, as the authors' baselines do.
    pub fn offsets(&self, period: &ControlPeriod, steps: usize, seed: u64, paper_tau: Option<usize>) -> Offsets {
        let lateness_ns: Vec<i64> = match self.order {
            Order::Iid => {
                let mut rng = Rng::new(seed, Stream::MeasuredJitter);
                (0..steps).map(|_| self.pooled_value(rng.next_u64() % self.total)).collect()
            }
            Order::Recorded => self.walk(seed, steps),
        };
        let half = period.max_offset();
        let mut clamped = 0;
        let mut gamma = Vec::with_capacity(steps + 1);
        gamma.push(0.0);
        for (i, l) in lateness_ns.into_iter().enumerate() {
            if paper_tau.is_some_and(|tau| (i + 1) % tau.max(1) == 0) {
                gamma.push(0.0);
                continue;
            }
            let g = self.scale * (l as f64 / 1e9);
            if g.abs() > half {
                clamped += 1;
                gamma.push(half.copysign(g));
            } else {
                gamma.push(g);
            }
        }
        Offsets { gamma, clamped }
    }

    /// The value of the sample ranked `rank` (0-based) in the pooled, sorted trace.
    fn pooled_value(&self, rank: u64) -> i64 {
        let at = self.pooled.partition_point(|v| v.1 <= rank);
        self.pooled[at.min(self.pooled.len() - 1)].0
    }

    /// `steps` samples of the trace in its order from sample seed·steps (wrapping).
    fn walk(&self, seed: u64, steps: usize) -> Vec<i64> {
        let mut at = ((seed as u128 * steps as u128) % self.total as u128) as u64;
        let mut out = Vec::with_capacity(steps);
        while out.len() < steps {
            let block = self.starts.partition_point(|s| *s <= at) - 1;
            let samples = self.block_samples(block, seed);
            let from = (at - self.starts[block]) as usize;
            let take = (samples.len() - from).min(steps - out.len());
            out.extend_from_slice(&samples[from..from + take]);
            at = (at + take as u64) % self.total;
        }
        out
    }

    /// A block's samples in the order they are replayed: as measured for a single
    /// sample, a seeded shuffle (keyed by seed and block) for a histogram block.
    fn block_samples(&self, block: usize, seed: u64) -> Vec<i64> {
        let values = &self.trace.blocks[block].values;
        let mut samples: Vec<i64> = values.iter().flat_map(|&(v, n)| std::iter::repeat_n(v, n as usize)).collect();
        if values.len() > 1 {
            let mut rng = Rng::keyed(seed, Stream::MeasuredJitter, &[block as u64]);
            for i in (1..samples.len()).rev() {
                samples.swap(i, rng.below(i + 1));
            }
        }
        samples
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use schedules::timing::validate_offsets;

    fn exact(values_ns: &[i64]) -> LatencyTrace {
        LatencyTrace {
            source: "hand-made".into(),
            blocks: values_ns.iter().map(|&v| Block { values: vec![(v, 1)] }).collect(),
            ordered: true,
        }
    }

    #[test]
    fn the_recorded_order_replays_a_trace_exactly_and_seeds_take_the_next_stretch() {
        let p = ControlPeriod::new(0.001, 1).unwrap();
        let m = MeasuredJitter::new(exact(&[10_000, 20_000, 0, 400_000, 30_000]), Order::Recorded, 1.0).unwrap();
        let g = m.offsets(&p, 4, 0, None);
        assert_eq!(g.gamma, vec![0.0, 10e-6, 20e-6, 0.0, 400e-6]);
        assert_eq!(g.clamped, 0);
        // Seed 1 starts at sample 4 and wraps around.
        assert_eq!(m.offsets(&p, 4, 1, None).gamma, vec![0.0, 30e-6, 10e-6, 20e-6, 0.0]);
        // Twice as slow a machine: 800 µs is past the 500 µs window, clamped and counted.
        let slow = m.scaled(2.0).unwrap().offsets(&p, 4, 0, None);
        assert_eq!(slow.gamma[4], 500e-6);
        assert_eq!(slow.clamped, 1);
        validate_offsets(&p, &slow.gamma).unwrap();
    }

    #[test]
    fn iid_draws_are_seeded_and_follow_the_distribution() {
        let p = ControlPeriod::new(0.01, 1).unwrap();
        let trace = LatencyTrace {
            source: "h".into(),
            blocks: vec![Block { values: vec![(1_000_000, 3), (3_000_000, 1)] }],
            ordered: false,
        };
        assert_eq!(MeasuredJitter::new(trace.clone(), Order::Recorded, 1.0), Err(TraceError::Unordered));
        let m = MeasuredJitter::new(trace, Order::Iid, 1.0).unwrap();
        let a = m.offsets(&p, 4000, 7, None);
        assert_eq!(a, m.offsets(&p, 4000, 7, None));
        assert_ne!(a, m.offsets(&p, 4000, 8, None));
        let late = a.gamma[1..].iter().filter(|g| **g == 3e-3).count() as f64 / 4000.0;
        assert!((late - 0.25).abs() < 0.03, "{late}");
        assert!(a.gamma[1..].iter().all(|g| *g == 1e-3 || *g == 3e-3));
        assert_eq!(m.quantile_s(0.5), 1e-3);
        assert_eq!(m.quantile_s(1.0), 3e-3);
    }

    #[test]
    fn histogram_blocks_keep_their_totals_in_the_recorded_order() {
        let p = ControlPeriod::new(0.01, 1).unwrap();
        let trace = LatencyTrace {
            source: "log".into(),
            blocks: vec![Block { values: vec![(1_000, 2), (2_000, 3)] }, Block { values: vec![(9_000, 5)] }],
            ordered: true,
        };
        let m = MeasuredJitter::new(trace, Order::Recorded, 1.0).unwrap();
        let g = m.offsets(&p, 10, 0, None).gamma;
        let first: Vec<f64> = g[1..6].to_vec();
        assert_eq!(first.iter().filter(|v| **v == 1e-6).count(), 2);
        assert_eq!(first.iter().filter(|v| **v == 2e-6).count(), 3);
        assert!(g[6..].iter().all(|v| *v == 9e-6));
    }

    #[test]
    fn zeros_stay_on_the_grid_and_paper_tau_pins_the_partition_ends() {
        let p = ControlPeriod::new(0.01, 1).unwrap();
        let zeros = MeasuredJitter::new(exact(&[0; 7]), Order::Recorded, 3.0).unwrap();
        assert!(zeros.offsets(&p, 30, 2, None).gamma.iter().all(|g| *g == 0.0));
        let m = MeasuredJitter::new(exact(&[1_000_000; 3]), Order::Iid, 1.0).unwrap();
        let g = m.offsets(&p, 45, 0, Some(20)).gamma;
        assert!(g.iter().enumerate().all(|(i, v)| (*v == 0.0) == (i % 20 == 0)));
        assert!(MeasuredJitter::new(exact(&[]), Order::Iid, 1.0).is_err());
        assert!(m.scaled(f64::NAN).is_err() && m.scaled(-1.0).is_err());
    }
}
