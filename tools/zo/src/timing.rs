//! `zo timing`: how precisely this machine realizes scheduled instants, strategy against
//! strategy in one run (interleaved blocks), with cyclictest as the machine's reference.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, SystemTime};

use adversary::pacing::latency_histogram;
use adversary::wait_study::{Comparison, External, Strategy, Wait, compare, percentile_curve};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};

use crate::chart::{Chart, Series};
use crate::cli::{TimingArgs, Toggle, WhenInstalled};
use crate::failure::{Classify, CmdResult, bad_input};
use crate::output::check_writable;
use crate::output::say;

/// cyclictest's histogram range (µs); wakes later than this are counted at its reported max.
const CYCLICTEST_HISTOGRAM_US: u64 = 10_000;

pub fn run(args: TimingArgs) -> CmdResult {
    if !(args.period_us.is_finite() && args.period_us >= 10.0) {
        return bad_input(format!("--period-us {}: must be at least 10", args.period_us));
    }
    if args.block == 0 || args.periods < args.block {
        return bad_input(format!(
            "--block {} with --periods {}: a block is at least 1 period and at most --periods",
            args.block, args.periods
        ));
    }
    if let Some(log) = &args.replot {
        return replot(log, &args);
    }
    let period = Duration::from_secs_f64(args.period_us * 1e-6);
    for w in &args.wait {
        if let Wait::Spin(margin) = w
            && *margin >= period
        {
            return bad_input(format!("--wait {w}: the margin is a whole period or more; that is `busy`"));
        }
    }
    let files = args.plot.iter().map(|p| ("--plot", p, &["svg", "png"][..]));
    for (flag, path, exts) in files.chain(args.hdr_log.iter().map(|p| ("--hdr-log", p, &["hlog"][..]))) {
        {
            let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
            if !ext.as_deref().is_some_and(|e| exts.contains(&e)) {
                return bad_input(format!("{flag} {}: the file must end in .{}", path.display(), exts.join(" or .")));
            }
            check_writable(flag, path)?;
        }
    }
    let cyclictest = match (args.cyclictest, installed("cyclictest")) {
        (WhenInstalled::Off, _) | (WhenInstalled::Auto, false) => false,
        (_, true) => true,
        (WhenInstalled::On, false) => {
            return bad_input("--cyclictest on: cyclictest is not installed (Debian: apt-get install rt-tests)");
        }
    };
    if args.stress_cpus.is_some() && !installed("stress-ng") {
        return bad_input("--stress-cpus: stress-ng is not installed (Debian: apt-get install stress-ng)");
    }

    let strategies = strategies(&args);
    let mut externals: Vec<(String, External)> = vec![];
    if cyclictest {
        externals.push(("cyclictest".into(), cyclictest_turn(args.period_us)));
    }
    let load = match args.stress_cpus {
        Some(n) => Some(Load::start(n).runtime("cannot start stress-ng")?),
        None => None,
    };
    let rounds = args.periods / args.block;
    let turns = rounds * (strategies.len() + externals.len()) as u64;
    let bar = crate::progress::Progress::new(turns, "[{bar:24}] {pos}/{len} blocks {msg}", !args.json);
    let mut blocks: Vec<(Histogram<u64>, u64, u64, String)> = vec![];
    let mut done = 0;
    let t0 = adversary::pacing::monotonic_ns();
    let wall_clock_start = SystemTime::now();
    let study = compare(period, args.block, rounds, &strategies, externals, |b, label| {
        done += 1;
        bar.set(done, label.to_string());
        if args.hdr_log.is_some() {
            blocks.push((b.lateness_ns.clone(), b.start_ns.saturating_sub(t0), b.wall_ns, label.to_string()));
        }
    })
    .map_err(anyhow::Error::msg)
    .runtime("the timing study failed")?;
    bar.finish();
    drop(load);

    if let Some(path) = &args.hdr_log {
        let log = interval_log(&blocks, wall_clock_start, &study)
            .map_err(anyhow::Error::msg)
            .runtime("cannot encode the interval log")?;
        schedules::schedule::atomic_write(path, &log).runtime(format!("cannot write {}", path.display()))?;
    }
    let chart = percentile_chart(&study, args.stress_cpus);
    for plot in &args.plot {
        chart.write_file(plot).runtime(format!("cannot write {}", plot.display()))?;
    }
    if args.json {
        let report = crate::reports::TimingReport {
            hdr_log: args.hdr_log.clone(),
            load: args.stress_cpus.map(|n| crate::reports::StressLoad { stress_ng_cpus: n }),
            plot: args.plot.clone(),
            timing: study,
        };
        say!("{}", crate::reports::sorted(&report));
    } else {
        print_table(&study, args.stress_cpus);
    }
    Ok(())
}

/// Redraws the percentile plot from an interval log: every tag's intervals summed, in the
/// order the tags first appear (the run's order).
fn replot(path: &std::path::Path, args: &TimingArgs) -> CmdResult {
    if args.plot.is_empty() {
        return bad_input("--replot: give --plot FILE.svg or FILE.png to draw");
    }
    for plot in &args.plot {
        let ext = plot.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if !matches!(ext.as_deref(), Some("svg" | "png")) {
            return bad_input(format!("--plot {}: the file must end in .svg or .png", plot.display()));
        }
        check_writable("--plot", plot)?;
    }
    let bytes = std::fs::read(path).bad_input(format!("--replot {}: cannot read", path.display()))?;
    let text = String::from_utf8_lossy(&bytes);
    // The period and block size, from the comment `zo timing` writes first.
    let period_us = text
        .lines()
        .find_map(|l| l.split("period ").nth(1).and_then(|r| r.split(' ').next()).and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or(args.period_us);
    let mut tags: Vec<(String, Histogram<u64>)> = vec![];
    for (tag, intervals) in crate::trace::interval_log(&bytes)
        .map_err(anyhow::Error::msg)
        .bad_input(format!("--replot {}", path.display()))?
    {
        let mut acc = latency_histogram();
        for h in &intervals {
            acc.add(h).map_err(|e| anyhow::anyhow!("{e:?}")).runtime("cannot add the intervals")?;
        }
        tags.push((tag, acc));
    }
    if tags.is_empty() {
        return bad_input(format!("--replot {}: no intervals in the log", path.display()));
    }
    let study = Comparison {
        period_us,
        block: 0,
        rounds: 0,
        wall_s: 0.0,
        entries: tags
            .into_iter()
            .map(|(label, h)| adversary::wait_study::EntryResult {
                periods: h.len(),
                lateness_us: adversary::pacing::percentiles_us(&h),
                misses: 0,
                cpu_busy: None,
                // The external reference (cyclictest) is the one dashed line.
                tuning: (label != "cyclictest").then(adversary::pacing::ThreadTuning::default),
                label,
                lateness_ns: h,
            })
            .collect(),
    };
    let chart = percentile_chart(&study, None);
    for plot in &args.plot {
        chart.write_file(plot).runtime(format!("cannot write {}", plot.display()))?;
    }
    say!("redrew {} strategies from {}", study.entries.len(), path.display());
    Ok(())
}

/// Every wait × SCHED_FIFO setting × pinning asked for.
fn strategies(args: &TimingArgs) -> Vec<Strategy> {
    let fifo: &[bool] = match args.fifo {
        Toggle::On => &[true],
        Toggle::Off => &[false],
        Toggle::Both => &[false, true],
    };
    let pins: Vec<Option<usize>> = match args.cpu {
        Some(c) => vec![None, Some(c)],
        None => vec![None],
    };
    let mut out = vec![];
    for &wait in &args.wait {
        for &fifo in fifo {
            for &cpu in &pins {
                out.push(Strategy { wait, fifo, cpu });
            }
        }
    }
    out
}

fn installed(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|paths| std::env::split_paths(&paths).any(|dir| dir.join(program).is_file()))
}

/// One cyclictest turn: `periods` loops at the same period, its histogram parsed back.
fn cyclictest_turn(period_us: f64) -> External {
    let interval = format!("{}", period_us.round() as u64);
    Box::new(move |periods| {
        let out = Command::new("cyclictest")
            .args(["-m", "-p", "80", "-q", "-i", &interval, "-l", &periods.to_string()])
            .args(["-h", &CYCLICTEST_HISTOGRAM_US.to_string()])
            .stdin(Stdio::null())
            .output()
            .map_err(|e| format!("cannot run: {e}"))?;
        if !out.status.success() {
            return Err(format!("exited with {}: {}", out.status, String::from_utf8_lossy(&out.stderr).trim()));
        }
        parse_cyclictest(&out.stdout)
    })
}

/// cyclictest's `-h` output as a histogram ([`crate::trace::cyclictest_rows`]).
fn parse_cyclictest(stdout: &[u8]) -> Result<Histogram<u64>, String> {
    let text = std::str::from_utf8(stdout).map_err(|e| e.to_string())?;
    let mut h = latency_histogram();
    for (us, count) in crate::trace::cyclictest_rows(text).map_err(|e| format!("printed no histogram: {e}"))? {
        h.record_n((us * 1000).max(1), count).map_err(|e| format!("{e:?}"))?;
    }
    Ok(h)
}

/// stress-ng for the length of the run; stopped when dropped.
struct Load(Child);

impl Load {
    fn start(cpus: usize) -> std::io::Result<Load> {
        let child = Command::new("stress-ng")
            .args(["--cpu", &cpus.to_string(), "--quiet"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?;
        // Let the workers start before the first block.
        std::thread::sleep(Duration::from_millis(300));
        Ok(Load(child))
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        // SIGTERM lets stress-ng stop its workers; SIGKILL would leave them running.
        // SAFETY: signalling our own child by its pid.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

fn interval_log(
    blocks: &[(Histogram<u64>, u64, u64, String)],
    start: SystemTime,
    study: &Comparison,
) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut serializer = V2DeflateSerializer::new();
    {
        let mut builder = IntervalLogWriterBuilder::new();
        builder
            .add_comment(&format!(
                "zo timing {}: lateness in ns, period {} us, blocks of {} periods, interleaved",
                env!("CARGO_PKG_VERSION"),
                study.period_us,
                study.block
            ))
            .with_start_time(start)
            .with_base_time(start)
            .with_max_value_divisor(1e3);
        let mut log = builder.begin_log_with(&mut out, &mut serializer).map_err(|e| e.to_string())?;
        for (h, offset_ns, wall_ns, label) in blocks {
            let tag = Tag::new(label).ok_or_else(|| format!("{label}: not a valid tag"))?;
            log.write_histogram(h, Duration::from_nanos(*offset_ns), Duration::from_nanos(*wall_ns), Some(tag))
                .map_err(|e| format!("{e:?}"))?;
        }
    }
    Ok(out)
}

/// The quantiles on the latency-by-percentile plot, up to the last one the count resolves.
fn quantiles(count: u64) -> Vec<f64> {
    let last = 1.0 - 1.0 / count.max(2) as f64;
    let mut q: Vec<f64> = [0.0, 0.5, 0.75, 0.9, 0.95, 0.99, 0.995, 0.999, 0.9995, 0.9999, 0.99995, 0.99999]
        .into_iter()
        .filter(|&q| q < last)
        .collect();
    q.push(last);
    q
}

fn percentile_chart(study: &Comparison, stress: Option<usize>) -> Chart {
    let series = study
        .entries
        .iter()
        .map(|e| Series {
            name: e.label.clone(),
            points: percentile_curve(&e.lateness_ns, &quantiles(e.periods))
                .into_iter()
                .map(|(q, us)| (1.0 / (1.0 - q), us.max(1e-3)))
                .collect(),
            spread: vec![],
            dashed: e.tuning.is_none(),
            marked: true,
        })
        .collect();
    let load = stress.map_or(String::new(), |n| format!(", stress-ng --cpu {n}"));
    Chart::Percentiles {
        title: format!(
            "Wake lateness by percentile: {} µs period, {} periods each, interleaved{load}",
            study.period_us,
            study.entries.first().map_or(0, |e| e.periods)
        ),
        series,
    }
}

fn print_table(study: &Comparison, stress: Option<usize>) {
    say!(
        "{} µs period, {} rounds of {}-period blocks per strategy, interleaved, in {:.1} s{}",
        study.period_us,
        study.rounds,
        study.block,
        study.wall_s,
        stress.map_or(String::new(), |n| format!(" under stress-ng --cpu {n}"))
    );
    say!(
        "  {:<24} {:>9} {:>9} {:>9} {:>9} {:>7} {:>9}",
        "strategy",
        "p50 µs",
        "p99 µs",
        "p99.9 µs",
        "max µs",
        "misses",
        "CPU busy"
    );
    for e in &study.entries {
        let l = &e.lateness_us;
        say!(
            "  {:<24} {:>9.2} {:>9.1} {:>9.1} {:>9.0} {:>7} {:>9}",
            e.label,
            l.p50,
            l.p99,
            l.p999,
            l.max,
            e.misses,
            e.cpu_busy.map_or("—".into(), |b| format!("{:.1}%", b * 100.0))
        );
    }
    for e in &study.entries {
        for r in e.tuning.iter().flat_map(|t| &t.refused) {
            say!("  {}: refused {r}", e.label);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclictest_histograms_parse_with_overflows_at_the_max() {
        let out = b"# /dev/cpu_dma_latency set to 0us\n# Histogram\n000019 000001\n000020 000002\n000021 000000\n\
            # Total: 000000005\n# Min Latencies: 00019\n# Avg Latencies: 00036\n# Max Latencies: 00248\n\
            # Histogram Overflows: 00002\n# Histogram Overflow at cycle number:\n# Thread 0: 00110 00111\n";
        let h = parse_cyclictest(out).unwrap();
        assert_eq!(h.len(), 5);
        assert!(h.equivalent(h.min(), 19_000));
        assert!(h.equivalent(h.max(), 248_000));
        assert!(parse_cyclictest(b"# Histogram\n").is_err());
        assert!(parse_cyclictest(b"# Histogram Overflows: 00001\n").is_err());
    }

    #[test]
    fn quantiles_stop_at_what_the_count_resolves() {
        let q = quantiles(1000);
        assert_eq!(*q.last().unwrap(), 0.999);
        assert!(q.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(quantiles(1), vec![0.0, 0.5]);
    }
}
