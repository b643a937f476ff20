//! `zo study jitter` on the built-in Hopper: at full amplitude its random and alternating
//! curves are exactly `zo eval`'s jitter baselines, results do not depend on the thread
//! count, and bad input exits 2 before any episode.

use std::process::Output;

use crate::common::zo;
use serde_json::Value;
use zo_tests::scratch_dir;

fn json(out: &Output) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn study(dir: &std::path::Path, threads: &str) -> Value {
    json(&zo(&[
        "study",
        "jitter",
        "--env",
        "Hopper-v4",
        "--out",
        dir.to_str().unwrap(),
        "--seeds",
        "0..2",
        "--scales",
        "0.5,1",
        "--steps",
        "150",
        "--threads",
        threads,
        "--json",
    ]))
}

#[test]
fn full_amplitude_is_the_jitter_baseline_and_threads_do_not_matter() {
    let dir = scratch_dir("study_jitter");
    let one = study(&dir, "1");
    let two = study(&scratch_dir("study_jitter_2"), "2");
    assert_eq!(one["curves"], two["curves"], "results depend on the thread count");
    let curves = one["curves"].as_array().unwrap();
    let shapes: Vec<&str> = curves.iter().map(|c| c["shape"].as_str().unwrap()).collect();
    assert_eq!(shapes, ["random", "alternating", "delay"]);
    for (shape, attack) in [("random", "random-jitter"), ("alternating", "alternating-jitter")] {
        let eval = json(&zo(&[
            "eval",
            "--env",
            "Hopper-v4",
            "--policy",
            "builtin",
            "--attack",
            attack,
            "--seeds",
            "0..2",
            "--steps",
            "150",
            "--json",
        ]));
        let curve = curves.iter().find(|c| c["shape"] == shape).unwrap();
        let points = curve["points"].as_array().unwrap();
        assert_eq!(points.len(), 3, "s = 0, 0.5, 1");
        assert_eq!(points[2]["scale"], 1.0);
        assert_eq!(points[2]["rewards"], eval["per_seed"], "{shape} at s = 1 differs from zo eval --attack {attack}");
    }
    let clean = json(&zo(&[
        "eval",
        "--env",
        "Hopper-v4",
        "--policy",
        "builtin",
        "--seeds",
        "0..2",
        "--steps",
        "150",
        "--json",
    ]));
    assert_eq!(one["clean"]["rewards"], clean["per_seed"]);
    let md = std::fs::read_to_string(dir.join("STUDY.md")).unwrap();
    assert!(md.contains("| shape | s at 10% loss | s at 50% loss |"), "{md}");
    assert!(std::fs::read_to_string(dir.join("jitter.svg")).unwrap().contains("alternating"));
    assert!(std::fs::read(dir.join("jitter.png")).unwrap().starts_with(b"\x89PNG"));
}

#[test]
fn bad_input_exits_2_before_any_episode() {
    let dir = scratch_dir("study_bad");
    let d = dir.to_str().unwrap();
    let cases: [(&[&str], &str); 4] = [
        (&["--env", "Hopper-v4", "--scales", "1.5"], "--scales 1.5"),
        (&["--env", "Hopper-v4", "--losses", "0"], "--losses 0"),
        (&["--env", "DubinsRejoin", "--protocol", "paper"], "paper"),
        (&["--env", "Walker2d-v4"], "no victim is built in for Walker2d-v4"),
    ];
    for (args, says) in cases {
        let mut all = vec!["study", "jitter", "--out", d];
        all.extend(args);
        let out = zo(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(!dir.join("study.json").exists());
}
