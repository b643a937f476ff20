//! The measured-jitter threat (`--attack measured-jitter:FILE`, `--gamma measured:FILE`,
//! `zo study jitter --measured`): deterministic for a seed, a hand-made trace replayed
//! exactly in recorded order, zeros equal to the clean episode and a constant trace to the
//! constant-delay study row bit for bit, all four record kinds read, bad records refused.

use std::path::{Path, PathBuf};
use std::process::Output;

use schedules::summary::RunSummary;
use zo_tests::scratch_dir;
use zo_tools::reports::{EvalReport, ReplayReport, RolloutReport, StudyJitterReport};

use crate::common::{alone, require_process_binaries, typed, zo};

fn eval_of(out: &Output) -> EvalReport {
    typed(out)
}

fn run_of(out: &Output) -> RunSummary {
    typed::<ReplayReport>(out).run
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `zo eval` of the built-in Hopper from seed 0 with `rest`, as it exits.
fn eval_seed_0(rest: &[&str]) -> Output {
    let mut args = vec!["eval", "--env", "Hopper-v4", "--policy", "builtin", "--seeds", "0"];
    args.extend(rest);
    zo(&args)
}

/// The typed report reads every field back (measured ones too) to the very bytes printed.
fn eval(attack: &str, extra: &[&str]) -> EvalReport {
    let mut args = vec!["eval", "--env", "Hopper-v4", "--policy", "builtin", "--attack", attack];
    args.extend(["--seeds", "0..2", "--steps", "120", "--json"]);
    args.extend(extra);
    eval_of(&zo(&args))
}

#[test]
fn a_trace_of_zeros_is_the_clean_episode_and_draws_are_seeded() {
    let dir = scratch_dir("measured_zeros");
    let zeros = write(&dir, "zeros.txt", &format!("lateness_us\n{}", "0\n".repeat(50)));
    let clean = eval("none", &[]);
    let measured = eval(&format!("measured-jitter:{}", zeros.display()), &[]);
    assert_eq!(measured.per_seed, clean.per_seed, "zero lateness must be the clean episode");
    assert_eq!(measured.measured.unwrap().order, "recorded");

    // A trace with real spread: the same seed draws the same offsets, another seed others.
    let values: Vec<String> = (0..400).map(|i| ((i * 7919) % 3000).to_string()).collect();
    let spread = write(&dir, "spread.txt", &format!("lateness_us\n{}\n", values.join("\n")));
    let attack = format!("measured-jitter:{}", spread.display());
    for order in ["iid", "recorded"] {
        let a = eval(&attack, &["--measured-order", order]);
        let b = eval(&attack, &["--measured-order", order]);
        assert_eq!(a.per_seed, b.per_seed, "{order}: not deterministic");
        assert_ne!(a.per_seed[0], a.per_seed[1], "{order}: seeds 0 and 1 drew the same offsets");
        assert_ne!(a.per_seed, clean.per_seed, "{order}: up to 3 ms of jitter changed nothing");
    }
    // Slowed down 10×, most offsets pass Hopper's ±4 ms: set to the edge and counted.
    let slow = eval(&attack, &["--measured-scale", "10"]);
    let clamped: usize = slow.measured.unwrap().clamped.iter().sum();
    assert!(clamped > 200, "clamped {clamped} of 360");
}

#[test]
fn the_recorded_order_replays_a_hand_made_trace_exactly() {
    let dir = scratch_dir("measured_exact");
    let lateness_us = [120.0, 0.0, 3999.0, 2500.5, 77.0, 1000.0];
    let text: Vec<String> = lateness_us.iter().map(|v| v.to_string()).collect();
    let trace = write(&dir, "trace.txt", &format!("lateness_us\n{}\n", text.join("\n")));
    // The same offsets by hand: γ_0 = 0, then each lateness (µs → s), seed 0 from the start.
    let gamma: Vec<f64> = std::iter::once(0.0).chain(lateness_us.iter().map(|us| us * 1e3 / 1e9)).collect();
    let gamma_file = write(&dir, "gamma.json", &serde_json::to_string(&gamma).unwrap());
    let rollout = |g: &str| -> RolloutReport {
        typed(&zo(&[
            "rollout",
            "--env",
            "Hopper-v4",
            "--seed",
            "0",
            "--policy",
            "builtin",
            "--steps",
            "6",
            "--gamma",
            g,
            "--json",
        ]))
    };
    let by_hand = rollout(gamma_file.to_str().unwrap());
    let measured = rollout(&format!("measured:{}", trace.display()));
    assert_eq!((measured.rewards, measured.observations), (by_hand.rewards, by_hand.observations));
    // The measured flags belong to measured offsets only.
    let out = zo(&["rollout", "--env", "Hopper-v4", "--seed", "0", "--random-actions", "1", "--measured-scale", "2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--gamma measured:FILE"));
}

#[test]
fn a_constant_trace_is_the_constant_delay_row_of_the_study() {
    let dir = scratch_dir("measured_constant");
    // Hopper: ΔT = 8 ms, so s = 0.5 is a 2 ms delay at every instant.
    let constant = write(&dir, "constant.txt", &format!("lateness_ms\n{}", "2\n".repeat(30)));
    let out = dir.join("study");
    let study: zo_tools::reports::StudyJitterReport = crate::common::typed(&zo(&[
        "study",
        "jitter",
        "--env",
        "Hopper-v4",
        "--out",
        out.to_str().unwrap(),
        "--seeds",
        "0..1",
        "--scales",
        "0.5,1",
        "--steps",
        "100",
        "--measured",
        constant.to_str().unwrap(),
        "--slowdowns",
        "1,3",
        "--worst-budget",
        "3",
        "--json",
    ]));
    let delay = study.curves.iter().find(|c| c.shape == "delay").unwrap();
    let at_half = &delay.points[1];
    assert_eq!(at_half.scale, 0.5);
    let rows = &study.measured.as_ref().unwrap().rows;
    assert_eq!(rows.len(), 2, "one record at two slow-downs");
    assert_eq!(rows[0].amplitude, 0.5);
    assert_eq!(rows[0].measured.rewards, at_half.rewards, "constant 2 ms ≠ the delay row at s = 0.5");
    // ×3: 6 ms is past the 4 ms window: every offset at the edge, the delay row at s = 1.
    assert_eq!((rows[1].amplitude, rows[1].clamped_fraction), (1.0, 1.0));
    assert_eq!(rows[1].measured.rewards, delay.points[2].rewards);
    // The worst case at the same amplitude is searched, and is at least as damaging as the
    // alternating pattern it always tries.
    for r in rows {
        assert!(r.zero_one.as_ref().unwrap().mean <= r.alternating.mean + 1e-9, "{r:?}");
    }
    let md = std::fs::read_to_string(out.join("STUDY.md")).unwrap();
    assert!(md.contains("## Measured jitter") && md.contains("k at 10% loss"), "{md}");
    assert!(std::fs::read_to_string(out.join("measured.svg")).unwrap().contains("measured constant.txt"));
}

#[test]
fn logs_histograms_and_recordings_are_read() {
    let dir = scratch_dir("measured_kinds");
    let hlog = dir.join("t.hlog");
    {
        let _alone = alone();
        let out = zo(&[
            "timing",
            "--periods",
            "60",
            "--block",
            "20",
            "--wait",
            "sleep,spin:100",
            "--fifo",
            "off",
            "--cyclictest",
            "off",
            "--hdr-log",
            hlog.to_str().unwrap(),
            "--json",
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let attack = format!("measured-jitter:{}", hlog.display());
    // Two strategies in the log: which one must be said.
    let out = zo(&["eval", "--env", "Hopper-v4", "--policy", "builtin", "--attack", &attack, "--seeds", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--measured-tag"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tagged = eval(&attack, &["--measured-tag", "sleep"]);
    let tagged = tagged.measured.unwrap();
    assert_eq!((tagged.samples, tagged.order.as_str()), (60, "recorded"));
    // The study takes the tags asked for side by side, and a record without tags whole.
    let plain = write(&dir, "plain.txt", "lateness_us\n10\n20\n");
    let study = |tags: &str| {
        zo(&[
            "study",
            "jitter",
            "--env",
            "Hopper-v4",
            "--out",
            dir.join("study").to_str().unwrap(),
            "--seeds",
            "0",
            "--scales",
            "1",
            "--steps",
            "30",
            "--slowdowns",
            "1",
            "--worst-budget",
            "0",
            "--measured",
            hlog.to_str().unwrap(),
            plain.to_str().unwrap(),
            "--measured-tag",
            tags,
            "--json",
        ])
    };
    let both: StudyJitterReport = typed(&study("sleep,spin100us"));
    let rows = both.measured.unwrap().rows;
    let sources: Vec<&str> = rows.iter().map(|r| r.source.as_str()).collect();
    assert_eq!(sources.len(), 3, "{sources:?}");
    assert!(sources[0].ends_with("#sleep") && sources[1].ends_with("#spin100us") && sources[2].ends_with("plain.txt"));
    assert!(rows[0].zero_one.is_none(), "--worst-budget 0 runs no search");
    let none = study("nope");
    assert_eq!(none.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&none.stderr).contains("none of the tags 'nope'"));

    let histogram = write(
        &dir,
        "cyclictest.txt",
        "# Histogram\n000010 000005\n000200 000002\n# Total: 000000007\n# Min Latencies: 00010\n\
         # Avg Latencies: 00064\n# Max Latencies: 00200\n# Histogram Overflows: 00000\n",
    );
    let h = eval(&format!("measured-jitter:{}", histogram.display()), &[]);
    let m = h.measured.unwrap();
    assert_eq!((m.order.as_str(), m.max_us), ("iid", 200.0), "a histogram keeps no order");
    let out =
        eval_seed_0(&["--attack", &format!("measured-jitter:{}", histogram.display()), "--measured-order", "recorded"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("keeps no order"));

    // A real run's recording: its actuation errors, as many as the run's summary counted.
    let _alone = require_process_binaries();
    // And the threat on the real-time processes, in lockstep: the offline episode exactly.
    let trace = write(&dir, "trace.txt", "lateness_us\n300\n0\n1200\n40\n3999\n");
    let live = run_of(&zo(&[
        "live",
        "--env",
        "Hopper-v4",
        "--policy",
        "builtin",
        "--steps",
        "60",
        "--speed",
        "0",
        "--attack",
        &format!("measured-jitter:{}", trace.display()),
        "--json",
    ]));
    assert!(live.bit_identical, "{live:?}");
    let offline = eval_of(&eval_seed_0(&[
        "--steps",
        "60",
        "--attack",
        &format!("measured-jitter:{}", trace.display()),
        "--json",
    ]));
    assert_eq!(live.total_reward.to_bits(), offline.per_seed[0].to_bits());
    let mcap = dir.join("run.mcap");
    let run = run_of(&zo(&[
        "live",
        "--env",
        "Hopper-v4",
        "--policy",
        "builtin",
        "--steps",
        "200",
        "--speed",
        "1",
        "--mcap",
        mcap.to_str().unwrap(),
        "--json",
    ]));
    let r = eval(&format!("measured-jitter:{}", mcap.display()), &[]);
    let r = r.measured.unwrap();
    assert!((190..=200).contains(&r.samples), "{} actuation errors from a 200-step run", r.samples);
    let summary_max = run.actuation_error_us.expect("actuation_error_us in the summary").max;
    let trace_max = r.max_us;
    // The summary's HdrHistogram keeps 3 significant digits.
    assert!(
        (trace_max - summary_max).abs() <= summary_max * 2e-3 + 1e-3,
        "trace max {trace_max} vs summary {summary_max}"
    );
}

#[test]
fn bad_records_exit_2_naming_what_is_wrong() {
    let dir = scratch_dir("measured_bad");
    let full = {
        let _alone = alone();
        let hlog = dir.join("full.hlog");
        let out = zo(&[
            "timing",
            "--periods",
            "40",
            "--block",
            "20",
            "--wait",
            "sleep",
            "--fifo",
            "off",
            "--cyclictest",
            "off",
            "--hdr-log",
            hlog.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        std::fs::read_to_string(&hlog).unwrap()
    };
    let truncated = &full[..full.len() - 40];
    let other_unit = full.replace("lateness in ns", "lateness in ms");
    let cases: Vec<(&str, String, &str)> = vec![
        ("empty.txt", String::new(), "empty"),
        ("truncated.hlog", truncated.to_string(), "truncated"),
        ("unit.hlog", other_unit, "in ms, not ns"),
        ("negative.txt", "lateness_us\n12\n-3\n".into(), "negative"),
        ("negative-cyclictest.txt", "# Histogram\n-00001 000004\n".into(), "negative"),
        ("words.txt", "hello world\n".into(), "not a lateness record"),
        ("nothing.txt", "lateness_us\n".into(), "no samples"),
    ];
    for (name, text, says) in &cases {
        let p = write(&dir, name, text);
        let out = eval_seed_0(&["--attack", &format!("measured-jitter:{}", p.display())]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(says) && err.contains(name), "{name}: {err}");
    }
    let missing = dir.join("missing.hlog");
    let out = zo(&[
        "eval",
        "--env",
        "Hopper-v4",
        "--policy",
        "builtin",
        "--attack",
        &format!("measured-jitter:{}", missing.display()),
    ]);
    assert_eq!(out.status.code(), Some(2));
    // Flags of measured jitter with another attack, a bad slow-down, a study's bad factors.
    let ok = write(&dir, "ok.txt", "lateness_us\n5\n");
    for (args, says) in [
        (vec!["--attack", "random-jitter", "--measured-scale", "2"], "apply to --attack measured-jitter"),
        (
            vec!["--attack", &format!("measured-jitter:{}", ok.display()), "--measured-scale", "-1"],
            "--measured-scale -1",
        ),
    ] {
        let mut all = vec!["eval", "--env", "Hopper-v4", "--policy", "builtin", "--seeds", "0"];
        all.extend(args.iter().copied());
        let out = zo(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let study = dir.join("study");
    let out = zo(&[
        "study",
        "jitter",
        "--env",
        "Hopper-v4",
        "--out",
        study.to_str().unwrap(),
        "--measured",
        ok.to_str().unwrap(),
        "--slowdowns",
        "0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--slowdowns 0"));
    assert!(!study.join("study.json").exists());
}
