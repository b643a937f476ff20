//! `zo study jitter`: a controller's tolerance of scheduler jitter — reward (mean ± std over
//! seeds) against the jitter amplitude s, for random, alternating and constant-delay
//! offsets, and the amplitude at which it loses X% of its clean reward; with `--measured`,
//! the jitter a real machine produced (each record at several slow-downs of the machine)
//! beside random, alternating and the Zero-One time attack at the same amplitude.

use std::fmt::Write;
use std::time::Instant;

use adversary::eval::{Jitter, jitter_episode};
use adversary::jitter::Shape;
use controller::bundle::Role;
use plant_sim::AnyPlant;
use schedules::schedule::atomic_write;
use serde::{Deserialize, Serialize};

use crate::chart::{Chart, Series};
use crate::cli::StudyJitterArgs;
use crate::eval::{check_protocol, victim_policy};
use crate::failure::{Classify, CmdResult, bad_input};
use crate::output::say;
use crate::policy_io::load_bundle;

pub mod measured;

/// One amplitude's episodes: their totals, lengths, mean and std.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Point {
    pub scale: f64,
    pub mean: f64,
    pub std: f64,
    pub rewards: Vec<f64>,
    pub steps: Vec<usize>,
}

/// One jitter shape over the amplitudes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curve {
    pub shape: String,
    pub points: Vec<Point>,
    /// (loss %, the amplitude s at which the mean falls below (100 − loss)% of clean; None:
    /// not within the sweep).
    pub tolerance: Vec<(f64, Option<f64>)>,
}

/// The study's flags, checked before any episode runs.
fn check_jitter_args(args: &StudyJitterArgs, steps: usize) -> CmdResult {
    check_protocol(args.protocol, &args.env)?;
    if args.seeds.0.is_empty() {
        return bad_input("--seeds: no seeds given");
    }
    if let Some(s) = args.scales.iter().find(|s| !(s.is_finite() && (0.0..=1.0).contains(*s))) {
        return bad_input(format!("--scales {s}: an amplitude is a fraction of ±ΔT/2, in [0, 1]"));
    }
    if let Some(l) = args.losses.iter().find(|l| !(l.is_finite() && **l > 0.0 && **l < 100.0)) {
        return bad_input(format!("--losses {l}: a loss is a percentage in (0, 100)"));
    }
    if steps == 0 || args.threads == 0 {
        return bad_input("--steps and --threads must be at least 1");
    }
    Ok(())
}

pub fn jitter(mut args: StudyJitterArgs) -> CmdResult {
    let plant = crate::failure::build_plant(&args.env)?;
    // The plant's own episode length unless --steps says otherwise, fixed here for the
    // whole study (and written into its record).
    let steps = args.steps.unwrap_or_else(|| plant.episode_steps());
    args.steps = Some(steps);
    check_jitter_args(&args, steps)?;
    let bundle = load_bundle(&args.policy, &plant, Role::Victim)?;
    let victim = victim_policy(&bundle, args.protocol);
    let traces = measured::traces(&args)?;
    crate::output::prepare_out_dir("--out", &args.out)?;

    let mut scales: Vec<f64> = args.scales.clone();
    scales.push(0.0);
    scales.sort_by(f64::total_cmp);
    scales.dedup();
    // Every (shape, scale > 0, seed) episode, plus the clean ones (s = 0) once.
    let mut jobs: Vec<(Option<Shape>, f64, u64)> = args.seeds.0.iter().map(|&seed| (None, 0.0, seed)).collect();
    for shape in Shape::ALL {
        for &s in scales.iter().filter(|s| **s > 0.0) {
            jobs.extend(args.seeds.0.iter().map(|&seed| (Some(shape), s, seed)));
        }
    }
    let started = Instant::now();
    let bar = crate::progress::Progress::new(jobs.len() as u64, "[{bar:24}] {pos}/{len} episodes {msg}", !args.json);
    let done = std::sync::atomic::AtomicU64::new(0);
    let threads = args.threads.min(jobs.len());
    let mut plants: Vec<AnyPlant> =
        (0..threads).map(|_| crate::failure::build_plant(&args.env)).collect::<Result<_, _>>()?;
    let results: Vec<(f64, usize)> =
        adversary::par::map_chunks(&mut plants, &jobs, |plant, _, &(shape, scale, seed)| {
            // s = 0 has no jitter to shape: the clean run.
            let shape_or_clean = shape.unwrap_or(Shape::Random);
            let e = jitter_episode(args.protocol, plant, &victim, Jitter::Shaped(shape_or_clean, scale), seed, steps);
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            bar.set(k, format!("{} s={scale}", shape.map_or("clean", Shape::name)));
            (e.total_reward, e.steps)
        });
    bar.finish();

    let n = args.seeds.0.len();
    let point = |from: usize, scale: f64| {
        let rewards: Vec<f64> = results[from..from + n].iter().map(|r| r.0).collect();
        let steps = results[from..from + n].iter().map(|r| r.1).collect();
        let (mean, std) = adversary::eval::mean_std(&rewards);
        Point { scale, mean, std, rewards, steps }
    };
    let clean = point(0, 0.0);
    let positive: Vec<f64> = scales.iter().copied().filter(|s| *s > 0.0).collect();
    let curves: Vec<Curve> = Shape::ALL
        .iter()
        .enumerate()
        .map(|(k, &shape)| {
            let mut points = vec![clean.clone()];
            points.extend(positive.iter().enumerate().map(|(j, &s)| point(n * (1 + k * positive.len() + j), s)));
            let tolerance = args.losses.iter().map(|&loss| (loss, tolerance(&points, clean.mean, loss))).collect();
            Curve { shape: shape.name().into(), points, tolerance }
        })
        .collect();

    let measured = match traces.is_empty() {
        true => None,
        false => Some(measured::run(&args, &traces, &victim, &bundle.sha256, steps, &clean)?),
    };

    let title =
        args.title.clone().unwrap_or_else(|| format!("Jitter tolerance of {} on {}", args.policy.display(), args.env));
    write_study(&args, &title, &clean, &curves, measured.as_ref(), started.elapsed().as_secs_f64())?;
    if args.json {
        let report = crate::reports::StudyJitterReport {
            study: "jitter".into(),
            env: args.env.name().into(),
            policy: args.policy.clone(),
            protocol: args.protocol.as_str().into(),
            seeds: args.seeds.0.clone(),
            clean,
            curves,
            measured,
            out: args.out.clone(),
        };
        say!("{}", crate::reports::sorted(&report));
    } else {
        say!("clean: {:.1} ± {:.1} over {n} seeds ({})", clean.mean, clean.std, args.protocol.as_str());
        for c in &curves {
            let tol: Vec<String> = c.tolerance.iter().map(|(l, s)| format!("{l}% loss at s = {}", fmt_s(*s))).collect();
            say!("  {:<12} {}", c.shape, tol.join(", "));
        }
        for t in measured.iter().flat_map(|m| &m.tolerance) {
            let tol: Vec<String> =
                t.slowdown_at_loss.iter().map(|(l, k)| format!("{l}% loss at slow-down {}", fmt_k(*k))).collect();
            say!("  measured {} (p99 {:.0} µs): {}", t.source, t.p99_us, tol.join(", "));
        }
        say!("wrote {}/STUDY.md, study.json and jitter.svg/.png", args.out.display());
    }
    Ok(())
}

/// The smallest amplitude at which the mean reward falls below (100 − loss)% of the clean
/// mean, interpolated linearly between grid points; None if it never does on the grid.
fn tolerance(points: &[Point], clean: f64, loss: f64) -> Option<f64> {
    // A fraction of the clean reward's magnitude, so a negative clean reward still works.
    let threshold = clean - clean.abs() * loss / 100.0;
    points.windows(2).find_map(|w| {
        let (a, b) = (&w[0], &w[1]);
        (b.mean < threshold).then(|| {
            if a.mean <= threshold || (a.mean - b.mean).abs() < 1e-12 {
                a.scale
            } else {
                a.scale + (b.scale - a.scale) * (a.mean - threshold) / (a.mean - b.mean)
            }
        })
    })
}

fn fmt_s(s: Option<f64>) -> String {
    s.map_or("> the sweep".into(), |s| format!("{s:.2}"))
}

fn fmt_k(k: Option<f64>) -> String {
    k.map_or("> the slow-downs".into(), |k| format!("×{k:.1}"))
}

fn write_study(
    args: &StudyJitterArgs,
    title: &str,
    clean: &Point,
    curves: &[Curve],
    measured: Option<&measured::Study>,
    wall_s: f64,
) -> CmdResult {
    let mut md = format!("# {title}\n\n");
    let _ = writeln!(
        md,
        "Victim `{}` on {}, protocol `{}`, seeds {}, at most {} steps. Amplitude s is a fraction of \
         ±ΔT/2: random = γ uniform in ±s·ΔT/2, alternating = ∓s·ΔT/2, delay = +s·ΔT/2 at every \
         instant. Mean ± population std over seeds. Clean (s = 0): **{:.1} ± {:.1}**.\n",
        args.policy.display(),
        args.env,
        args.protocol.as_str(),
        args.seeds.0.iter().map(u64::to_string).collect::<Vec<_>>().join(","),
        args.steps.unwrap_or_default(),
        clean.mean,
        clean.std
    );
    let _ = writeln!(md, "## Tolerance\n");
    let losses: Vec<String> = args.losses.iter().map(|l| format!("s at {l}% loss")).collect();
    let _ = writeln!(md, "| shape | {} |\n|---|{}", losses.join(" | "), "---|".repeat(losses.len()));
    for c in curves {
        let cells: Vec<String> = c.tolerance.iter().map(|(_, s)| fmt_s(*s)).collect();
        let _ = writeln!(md, "| {} | {} |", c.shape, cells.join(" | "));
    }
    let _ = writeln!(md, "\n![{title}](jitter.svg)\n\n## Every amplitude\n");
    let shapes: Vec<&str> = curves.iter().map(|c| c.shape.as_str()).collect();
    let _ = writeln!(md, "| s | {} |\n|---|{}", shapes.join(" | "), "---|".repeat(shapes.len()));
    for j in 0..curves[0].points.len() {
        let cells: Vec<String> =
            curves.iter().map(|c| format!("{:.1} ± {:.1}", c.points[j].mean, c.points[j].std)).collect();
        let _ = writeln!(md, "| {} | {} |", curves[0].points[j].scale, cells.join(" | "));
    }
    if let Some(m) = measured {
        measured::write_markdown(&mut md, args, clean, m);
    }
    let mut rerun = format!(
        "zo study jitter --env {} --policy {} --out {} --seeds {} --protocol {}",
        args.env.argument(),
        args.policy.display(),
        args.out.display(),
        args.seeds.0.iter().map(u64::to_string).collect::<Vec<_>>().join(","),
        args.protocol.as_str()
    );
    if measured.is_some() {
        let files: Vec<String> = args.measured.iter().map(|p| p.display().to_string()).collect();
        let k: Vec<String> = args.slowdowns.iter().map(f64::to_string).collect();
        rerun += &format!(
            " --measured {} --slowdowns {} --worst-budget {}",
            files.join(" "),
            k.join(","),
            args.worst_budget
        );
        if let Some(o) = args.measured_order {
            rerun +=
                &format!(" --measured-order {}", if o == crate::cli::MeasuredOrder::Iid { "iid" } else { "recorded" });
        }
        if !args.measured_tag.is_empty() {
            rerun += &format!(" --measured-tag '{}'", args.measured_tag.join(","));
        }
    }
    let _ = writeln!(md, "\nWritten in {wall_s:.0} s. Re-run: `{rerun}`");
    let summary = crate::reports::StudyJitterFile {
        format: crate::reports::STUDY_JITTER_FORMAT.into(),
        env: args.env.name().into(),
        policy: args.policy.clone(),
        protocol: args.protocol.as_str().into(),
        seeds: args.seeds.0.clone(),
        steps: args.steps.unwrap_or_default(),
        clean: clean.clone(),
        curves: curves.to_vec(),
        measured: measured.cloned(),
    };
    let chart = Chart::Lines {
        title: title.into(),
        x_label: "jitter amplitude s (fraction of ±ΔT/2)".into(),
        y_label: "total reward (mean ± std over seeds)".into(),
        series: curves
            .iter()
            .map(|c| Series {
                name: c.shape.clone(),
                points: c.points.iter().map(|p| (p.scale, p.mean)).collect(),
                spread: c.points.iter().map(|p| p.std).collect(),
                dashed: c.shape == "delay",
                marked: true,
            })
            .collect(),
        log_x: false,
    };
    let write = |name: &str, bytes: &[u8]| {
        atomic_write(&args.out.join(name), bytes).runtime(format!("cannot write {}/{name}", args.out.display()))
    };
    let summary = serde_json::to_string_pretty(&crate::reports::sorted(&summary)).expect("json");
    write("study.json", (summary + "\n").as_bytes())?;
    write("STUDY.md", md.as_bytes())?;
    chart.write(&args.out, "jitter").runtime(format!("cannot write the chart in {}", args.out.display()))?;
    if let Some(m) = measured {
        measured::chart(title, m)
            .write(&args.out, "measured")
            .runtime(format!("cannot write the chart in {}", args.out.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(means: &[(f64, f64)]) -> Vec<Point> {
        means.iter().map(|&(scale, mean)| Point { scale, mean, std: 0.0, rewards: vec![], steps: vec![] }).collect()
    }

    #[test]
    fn tolerance_interpolates_between_grid_points() {
        let p = points(&[(0.0, 1000.0), (0.5, 950.0), (1.0, 450.0)]);
        // 10% loss: 900 is crossed between 0.5 (950) and 1.0 (450): 0.5 + 0.5·50/500.
        assert!((tolerance(&p, 1000.0, 10.0).unwrap() - 0.55).abs() < 1e-12);
        assert_eq!(tolerance(&p, 1000.0, 60.0), None);
        // A negative clean reward: losing 50% of its magnitude means falling below −150.
        let n = points(&[(0.0, -100.0), (1.0, -200.0)]);
        assert!((tolerance(&n, -100.0, 50.0).unwrap() - 0.5).abs() < 1e-12);
    }
}
