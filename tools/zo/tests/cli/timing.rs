//! `zo timing` as a user runs it: strategies interleaved in one run, cyclictest beside them
//! when installed, the interval log read back by HdrHistogram's own Python reader, the plot,
//! and bad input refused with exit 2 before anything is measured.

use std::process::{Command, Output};

use serde_json::Value;
use zo_tests::{installed, reference_python_or_skip, scratch_dir, skip};

use zo_tools::reports::{StressLoad, TimingReport};

use crate::common::{alone, typed, zo};

fn timing(args: &[&str]) -> Output {
    zo(&[&["timing"], args].concat())
}

#[test]
fn strategies_run_interleaved_and_the_interval_log_reads_back() {
    let _alone = alone();
    let dir = scratch_dir("timing_compare");
    let (plot, log) = (dir.join("timing.svg"), dir.join("timing.hlog"));
    let out = timing(&[
        "--period-us",
        "500",
        "--periods",
        "300",
        "--block",
        "100",
        "--wait",
        "sleep,spin:50,busy",
        "--fifo",
        "off",
        "--plot",
        plot.to_str().unwrap(),
        "--hdr-log",
        log.to_str().unwrap(),
        "--json",
    ]);
    let report: TimingReport = typed(&out);
    let entries = &report.timing.entries;
    let labels: Vec<&str> = entries.iter().map(|e| e.label.as_str()).collect();
    let with_cyclictest = installed("cyclictest");
    let mut want = vec!["sleep", "spin50us", "busy"];
    if with_cyclictest {
        want.push("cyclictest");
    } else {
        skip(
            "strategies_run_interleaved_and_the_interval_log_reads_back (its cyclictest column)",
            "cyclictest is not installed (Debian rt-tests)",
        );
    }
    assert_eq!(labels, want);
    assert_eq!((report.plot, report.hdr_log, report.load), (vec![plot.clone()], Some(log.clone()), None));
    for e in entries {
        assert_eq!(e.periods, 300, "{}", e.label);
        let l = &e.lateness_us;
        assert!(l.p50 <= l.p99 && l.p99 <= l.max, "{}: {l:?}", e.label);
    }
    let busy = entries[2].cpu_busy.unwrap();
    let sleep = entries[0].cpu_busy.unwrap();
    assert!(busy > 0.5 && sleep < busy, "CPU busy: busy-poll {busy}, sleep {sleep}");
    let svg = std::fs::read_to_string(&plot).unwrap();
    for label in &want {
        assert!(svg.contains(label), "the plot's legend lacks {label}");
    }

    // The log alone redraws the plot (no measuring).
    let replot = dir.join("replot.png");
    let out = timing(&["--replot", log.to_str().unwrap(), "--plot", replot.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("redrew {} strategies", want.len())));
    assert!(std::fs::read(&replot).unwrap().starts_with(b"\x89PNG"));

    // HdrHistogram's Python port reads the log: one interval per block, tagged, and the
    // per-tag totals equal what zo reported.
    let Some(python) = reference_python_or_skip("timing interval log") else { return };
    let script = r#"
import json, sys
from hdrh.log import HistogramLogReader
from hdrh.histogram import HdrHistogram
reader = HistogramLogReader(sys.argv[1], HdrHistogram(1, 100_000_000_000, 3))
tags = {}
blocks = 0
while True:
    h = reader.get_next_interval_histogram()
    if h is None:
        break
    blocks += 1
    acc = tags.setdefault(h.get_tag(), HdrHistogram(1, 100_000_000_000, 3))
    acc.add(h)
print(json.dumps({"blocks": blocks, "tags": {t: {"count": a.get_total_count(), "max_ns": a.get_max_value(),
                  "p99_ns": a.get_value_at_percentile(99.0)} for t, a in tags.items()}}))
"#;
    let read = Command::new(&python).args(["-c", script, log.to_str().unwrap()]).output().unwrap();
    assert!(read.status.success(), "hdrh: {}", String::from_utf8_lossy(&read.stderr));
    let got: Value = serde_json::from_slice(&read.stdout).unwrap();
    assert_eq!(got["blocks"], 3 * want.len());
    for e in entries {
        let t = &got["tags"][&e.label];
        assert_eq!(t["count"], 300, "{}", e.label);
        // Same histogram, so the same bucket: equal to HdrHistogram's 3 significant digits.
        let ours = e.lateness_us.max * 1e3;
        let theirs = t["max_ns"].as_f64().unwrap();
        assert!((ours - theirs).abs() <= 1e-3 * ours.max(1000.0), "{}: max {ours} vs {theirs}", e.label);
        let (ours, theirs) = (e.lateness_us.p99 * 1e3, t["p99_ns"].as_f64().unwrap());
        assert!((ours - theirs).abs() <= 2e-3 * ours.max(1000.0), "{}: p99 {ours} vs {theirs}", e.label);
    }
}

#[test]
fn pinning_and_fifo_multiply_the_strategies_and_a_load_runs_beside() {
    let _alone = alone();
    if !installed("stress-ng") {
        return skip(
            "pinning_and_fifo_multiply_the_strategies_and_a_load_runs_beside",
            "stress-ng is not installed (Debian stress-ng)",
        );
    }
    let out = timing(&[
        "--periods",
        "40",
        "--block",
        "20",
        "--wait",
        "spin:100",
        "--fifo",
        "both",
        "--cpu",
        "0",
        "--cyclictest",
        "off",
        "--stress-cpus",
        "1",
        "--json",
    ]);
    let report: TimingReport = typed(&out);
    let labels: Vec<&str> = report.timing.entries.iter().map(|e| e.label.as_str()).collect();
    assert_eq!(labels, ["spin100us", "spin100us-cpu0", "spin100us-fifo", "spin100us-fifo-cpu0"]);
    assert_eq!(report.load, Some(StressLoad { stress_ng_cpus: 1 }));
    // The load is stopped with the run: no stress-ng left behind.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let left = Command::new("pgrep").args(["-x", "stress-ng"]).output().unwrap();
    assert!(!left.status.success(), "stress-ng still running: {}", String::from_utf8_lossy(&left.stdout));
}

#[test]
fn bad_input_exits_2_and_names_the_flag() {
    let dir = scratch_dir("timing_bad");
    let jpg = dir.join("t.jpg");
    let log = dir.join("t.txt");
    let cases: [(&[&str], &str); 6] = [
        (&["--wait", "spin:1500"], "--wait spin:1500"),
        (&["--wait", "nap"], "a wait is sleep, spin:MICROSECONDS or busy"),
        (&["--block", "0"], "--block 0"),
        (&["--periods", "10", "--block", "20"], "--block 20 with --periods 10"),
        (&["--plot", jpg.to_str().unwrap()], ".svg or .png"),
        (&["--hdr-log", log.to_str().unwrap()], ".hlog"),
    ];
    for (args, says) in cases {
        let out = timing(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(!jpg.exists() && !log.exists());
}
