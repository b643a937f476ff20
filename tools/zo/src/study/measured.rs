//! `zo study jitter --measured`: what the jitter a machine really produces does to a
//! controller. Each record (each tag of an interval log) is applied at several slow-downs k
//! of the machine (γ = k·lateness); beside each row, random and alternating jitter and the
//! Zero-One time attack at the same amplitude s = min(1, k·max lateness / (ΔT/2)), so the
//! measured jitter sits between the synthetic shapes and the worst case the window allows.

use adversary::eval::{Jitter, jitter_episode};
use adversary::jitter::Shape;
use adversary::measured::{LatencyTrace, MeasuredJitter};
use controller::BundlePolicy;
use plant_sim::{AnyPlant, Plant};
use schedules::protocol::{PAPER_TAU, Protocol};
use schedules::schedule::Threat;
use serde::{Deserialize, Serialize};

use super::{Point, tolerance};
use crate::cli::StudyJitterArgs;
use crate::failure::{Classify, CmdResult, Failure, attack_failure, bad_input, config_failure};

/// One record at one slow-down, and its comparisons at the same amplitude.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Row {
    pub source: String,
    pub slowdown: f64,
    /// The amplitude s ∈ [0, 1] the record reaches at this slow-down (its largest offset
    /// over ±ΔT/2, capped at the window).
    pub amplitude: f64,
    /// The share of drawn offsets past ±ΔT/2, set to the window's edge.
    pub clamped_fraction: f64,
    pub measured: Point,
    pub random: Point,
    pub alternating: Point,
    /// The Zero-One time attack's episodes with γ within ±s·ΔT/2 (absent: --worst-budget 0).
    pub zero_one: Option<Point>,
}

/// Per record: the slow-down at which the measured jitter's mean first falls below each
/// loss (interpolated; None: not within the slow-downs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerance {
    pub source: String,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub order: String,
    pub slowdown_at_loss: Vec<(f64, Option<f64>)>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    pub window_us: f64,
    pub worst_budget: usize,
    pub rows: Vec<Row>,
    pub tolerance: Vec<Tolerance>,
}

/// Every trace the study's `--measured` files hold (each tag of a log, or only
/// `--measured-tag`), refused before anything runs.
pub fn traces(args: &StudyJitterArgs) -> CmdResult<Vec<LatencyTrace>> {
    if args.measured.is_empty() {
        if args.measured_order.is_some() || !args.measured_tag.is_empty() {
            return bad_input("--measured-order and --measured-tag apply to --measured FILE…");
        }
        return Ok(vec![]);
    }
    if args.slowdowns.is_empty() {
        return bad_input("--slowdowns: give at least one factor");
    }
    if let Some(k) = args.slowdowns.iter().find(|k| !(k.is_finite() && **k > 0.0)) {
        return bad_input(format!("--slowdowns {k}: a slow-down is a finite number > 0"));
    }
    let mut out = vec![];
    for path in &args.measured {
        let all =
            crate::trace::read_traces(path).map_err(|e| Failure::bad(format!("--measured {}: {e}", path.display())))?;
        // The tags pick among a log's strategies; a record without tags is taken whole.
        let tagged = all.iter().any(|t| !crate::trace::tag_of(t).is_empty());
        let picked: Vec<LatencyTrace> = match (tagged, args.measured_tag.is_empty()) {
            (true, false) => {
                all.into_iter().filter(|t| args.measured_tag.iter().any(|w| w == crate::trace::tag_of(t))).collect()
            }
            _ => all,
        };
        if picked.is_empty() {
            let tags = args.measured_tag.join(",");
            return bad_input(format!("--measured {}: none of the tags '{tags}' in it", path.display()));
        }
        for t in &picked {
            // Refuse an order the record cannot give before any episode runs.
            crate::trace::threat(t.clone(), args.measured_order, 1.0)
                .map_err(|e| Failure::bad(format!("--measured {}: {e}", t.source)))?;
        }
        out.extend(picked);
    }
    Ok(out)
}

/// The measured rows: episodes on `threads` plants, then the worst-case searches.
pub fn run(
    args: &StudyJitterArgs,
    traces: &[LatencyTrace],
    victim: &BundlePolicy,
    policy_sha256: &str,
    steps: usize,
    clean: &Point,
) -> CmdResult<Study> {
    let plant = crate::failure::build_plant(&args.env)?;
    let period = args.protocol.period(&plant.period(), true).runtime("the study's period")?;
    let half = period.max_offset();
    let tau = (args.protocol == Protocol::Paper).then_some(PAPER_TAU);
    let seeds = &args.seeds.0;

    // (trace, slow-down) → the threat and its amplitude.
    let mut cases: Vec<(usize, f64, MeasuredJitter, f64)> = vec![];
    for (t, trace) in traces.iter().enumerate() {
        for &k in &args.slowdowns {
            let m = crate::trace::threat(trace.clone(), args.measured_order, k).map_err(Failure::bad)?;
            let amplitude = (k * m.max_abs_s() / half).min(1.0);
            cases.push((t, k, m, amplitude));
        }
    }
    // Every episode: per case, the measured, random and alternating at its amplitude.
    #[derive(Clone, Copy)]
    enum Kind {
        Measured,
        Shaped(Shape),
    }
    let kinds = [Kind::Measured, Kind::Shaped(Shape::Random), Kind::Shaped(Shape::Alternating)];
    let jobs: Vec<(usize, Kind, u64)> = (0..cases.len())
        .flat_map(|c| kinds.iter().flat_map(move |&kind| seeds.iter().map(move |&s| (c, kind, s))))
        .collect();
    let bar =
        crate::progress::Progress::new(jobs.len() as u64, "[{bar:24}] {pos}/{len} measured episodes {msg}", !args.json);
    let done = std::sync::atomic::AtomicU64::new(0);
    let threads = args.threads.min(jobs.len()).max(1);
    let mut plants: Vec<AnyPlant> =
        (0..threads).map(|_| crate::failure::build_plant(&args.env)).collect::<Result<_, _>>()?;
    let results: Vec<(f64, usize)> = adversary::par::map_chunks(&mut plants, &jobs, |plant, _, &(c, kind, seed)| {
        let (_, k, m, amplitude) = &cases[c];
        let jitter = match kind {
            Kind::Measured => Jitter::Measured(m),
            Kind::Shaped(shape) => Jitter::Shaped(shape, *amplitude),
        };
        let e = jitter_episode(args.protocol, plant, victim, jitter, seed, steps);
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        bar.set(n, format!("×{k}"));
        (e.total_reward, e.steps)
    });
    bar.finish();
    let n = seeds.len();
    let point = |from: usize, scale: f64| {
        let rewards: Vec<f64> = results[from..from + n].iter().map(|r| r.0).collect();
        let steps = results[from..from + n].iter().map(|r| r.1).collect();
        let (mean, std) = adversary::eval::mean_std(&rewards);
        Point { scale, mean, std, rewards, steps }
    };

    let worst = worst_cases(args, victim, policy_sha256, steps, &cases.iter().map(|c| c.3).collect::<Vec<_>>())?;
    let rows: Vec<Row> = cases
        .iter()
        .enumerate()
        .map(|(c, (t, k, m, amplitude))| {
            let clamped: usize = seeds.iter().map(|&s| m.offsets(&period, steps, s, tau).clamped).sum();
            let base = c * kinds.len() * n;
            Row {
                source: traces[*t].source.clone(),
                slowdown: *k,
                amplitude: *amplitude,
                clamped_fraction: clamped as f64 / (steps * n).max(1) as f64,
                measured: point(base, *amplitude),
                random: point(base + n, *amplitude),
                alternating: point(base + 2 * n, *amplitude),
                zero_one: worst.iter().find(|w| w.scale.to_bits() == amplitude.to_bits()).cloned(),
            }
        })
        .collect();
    let tolerance = traces.iter().map(|trace| trace_tolerance(args, trace, &rows, clean)).collect();
    Ok(Study { window_us: half * 1e6, worst_budget: args.worst_budget, rows, tolerance })
}

/// How much slow-down a trace's measured jitter takes before the reward falls by each of
/// `--losses` (its rows' measured points, with the clean run at slow-down 0).
fn trace_tolerance(args: &StudyJitterArgs, trace: &LatencyTrace, rows: &[Row], clean: &Point) -> Tolerance {
    let m = crate::trace::threat(trace.clone(), args.measured_order, 1.0).expect("checked in traces()");
    let mut points = vec![Point { scale: 0.0, ..clean.clone() }];
    points.extend(
        rows.iter().filter(|r| r.source == trace.source).map(|r| Point { scale: r.slowdown, ..r.measured.clone() }),
    );
    points.sort_by(|a, b| a.scale.total_cmp(&b.scale));
    Tolerance {
        source: trace.source.clone(),
        p50_us: m.quantile_s(0.5) * 1e6,
        p99_us: m.quantile_s(0.99) * 1e6,
        max_us: m.max_abs_s() * 1e6,
        order: m.order().name().into(),
        slowdown_at_loss: args.losses.iter().map(|&l| (l, tolerance(&points, clean.mean, l))).collect(),
    }
}

/// The Zero-One time attack (the strongest search, γ within ±s·ΔT/2) per distinct
/// amplitude s > 0 and seed: the worst case the measured rows are compared with.
fn worst_cases(
    args: &StudyJitterArgs,
    victim: &BundlePolicy,
    policy_sha256: &str,
    steps: usize,
    amplitudes: &[f64],
) -> CmdResult<Vec<Point>> {
    if args.worst_budget == 0 {
        return Ok(vec![]);
    }
    let mut distinct: Vec<f64> = amplitudes.iter().copied().filter(|s| *s > 0.0).collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup_by(|a, b| a.to_bits() == b.to_bits());
    let plant = crate::failure::build_plant(&args.env)?;
    let search = crate::strongest::Search::strongest(
        args.protocol,
        &args.env,
        Threat::Timing,
        0.0,
        // τ = 20: zo optimize's default for the time threat under the design protocol (the
        // paper protocol's Hopper/Walker2d default, the whole episode, is not what a study of
        // per-period jitter compares against).
        PAPER_TAU,
        args.worst_budget,
    );
    let candidates = crate::optimize::candidates(&plant, &args.env, &search)?;
    let total = (distinct.len() * args.seeds.0.len()) as u64;
    let bar = crate::progress::Progress::new(total, "[{bar:24}] {pos}/{len} worst-case searches {msg}", !args.json);
    let mut out = vec![];
    for (j, &s) in distinct.iter().enumerate() {
        let mut rewards = vec![];
        let mut lengths = vec![];
        for (i, &seed) in args.seeds.0.iter().enumerate() {
            let mut cfg = search.config(seed, steps, args.threads);
            cfg.time_amplitude = s;
            cfg.validate().map_err(config_failure)?;
            let screened = adversary::screen::optimize_screened(
                crate::optimize::target(&args.env, victim, policy_sha256),
                &cfg,
                &candidates,
                search.screen_restarts,
                |_| {},
            )
            .map_err(attack_failure)?;
            let summary = &screened.outcome.schedule.summary;
            rewards.push(summary.total_reward);
            lengths.push(summary.steps);
            bar.set((j * args.seeds.0.len() + i + 1) as u64, format!("s = {s:.3}, seed {seed}"));
        }
        let (mean, std) = adversary::eval::mean_std(&rewards);
        out.push(Point { scale: s, mean, std, rewards, steps: lengths });
    }
    bar.finish();
    Ok(out)
}

/// The measured rows as STUDY.md sections: per record the slow-down at each loss, then
/// every row beside its comparisons.
pub fn write_markdown(md: &mut String, args: &StudyJitterArgs, clean: &Point, study: &Study) {
    use std::fmt::Write;
    let _ = writeln!(
        md,
        "\n## Measured jitter\n\nRecords (folders in study.json): {}. Each record's lateness L applied as γ = k·L at machine slow-down k \
         (±ΔT/2 = ±{:.1} µs; offsets past it set to the edge and counted). s = min(1, k·max L / (ΔT/2)): \
         random and alternating jitter and the Zero-One time attack (γ within ±s·ΔT/2, budget {}) at \
         the same amplitude. Loss is against the clean mean {:.1}; steps is the mean episode length \
         (below {}: a fall).\n",
        study.tolerance.iter().map(|t| format!("`{}`", t.source)).collect::<Vec<_>>().join(", "),
        study.window_us,
        study.worst_budget,
        clean.mean,
        args.steps.unwrap_or_default()
    );
    let losses: Vec<String> = args.losses.iter().map(|l| format!("k at {l}% loss")).collect();
    let _ = writeln!(
        md,
        "| record | order | p50 µs | p99 µs | max µs | {} |\n|---|---|---|---|---|{}",
        losses.join(" | "),
        "---|".repeat(losses.len())
    );
    for t in &study.tolerance {
        let cells: Vec<String> = t.slowdown_at_loss.iter().map(|(_, k)| super::fmt_k(*k)).collect();
        let _ = writeln!(
            md,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {} |",
            short(&t.source),
            t.order,
            t.p50_us,
            t.p99_us,
            t.max_us,
            cells.join(" | ")
        );
    }
    let loss = |p: &Point| 100.0 * (clean.mean - p.mean) / clean.mean.abs().max(1e-12);
    let mean_steps = |p: &Point| p.steps.iter().sum::<usize>() as f64 / p.steps.len().max(1) as f64;
    let _ = writeln!(
        md,
        "\n| record | k | s | clamped | measured | loss | steps | random at s | alternating at s | Zero-One at s |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in &study.rows {
        let zero_one = r.zero_one.as_ref().map_or("—".to_string(), |p| {
            format!("{:.1} ± {:.1} ({:.0} %, {:.0} steps)", p.mean, p.std, loss(p), mean_steps(p))
        });
        let _ = writeln!(
            md,
            "| {} | {} | {:.4} | {:.2} % | {:.1} ± {:.1} | {:.1} % | {:.0} | {:.1} ± {:.1} | {:.1} ± {:.1} | {zero_one} |",
            short(&r.source),
            r.slowdown,
            r.amplitude,
            100.0 * r.clamped_fraction,
            r.measured.mean,
            r.measured.std,
            loss(&r.measured),
            mean_steps(&r.measured),
            r.random.mean,
            r.random.std,
            r.alternating.mean,
            r.alternating.std
        );
    }
    let _ = writeln!(md, "\n![measured jitter against the machine's slow-down](measured.svg)");
}

/// Reward against the machine's slow-down: each record's measured jitter (solid) and the
/// Zero-One time attack at the same amplitude (dashed).
pub fn chart(title: &str, study: &Study) -> crate::chart::Chart {
    use crate::chart::{Chart, Series};
    let mut series = vec![];
    for t in &study.tolerance {
        let rows: Vec<&Row> = study.rows.iter().filter(|r| r.source == t.source).collect();
        series.push(Series {
            name: format!("measured {}", short(&t.source)),
            points: rows.iter().map(|r| (r.slowdown, r.measured.mean)).collect(),
            spread: rows.iter().map(|r| r.measured.std).collect(),
            dashed: false,
            marked: true,
        });
        if rows.iter().all(|r| r.zero_one.is_some()) {
            series.push(Series {
                name: format!("Zero-One at the same s ({})", short(&t.source)),
                points: rows.iter().map(|r| (r.slowdown, r.zero_one.as_ref().map_or(0.0, |p| p.mean))).collect(),
                spread: rows.iter().map(|r| r.zero_one.as_ref().map_or(0.0, |p| p.std)).collect(),
                dashed: true,
                marked: true,
            });
        }
    }
    Chart::Lines {
        title: format!("{title}: measured jitter"),
        x_label: "machine slow-down k (γ = k·measured lateness)".into(),
        y_label: "total reward (mean ± std over seeds)".into(),
        series,
        log_x: true,
    }
}

/// A record's name without its folders.
fn short(source: &str) -> String {
    source.rsplit('/').next().unwrap_or(source).to_string()
}
