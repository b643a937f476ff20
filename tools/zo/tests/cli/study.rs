//! `zo study jitter` on the built-in Hopper: at full amplitude its random and alternating
//! curves are exactly `zo eval`'s jitter baselines, results do not depend on the thread
//! count, and bad input exits 2 before any episode.

use zo_tests::scratch_dir;
use zo_tools::reports::{EvalReport, STUDY_JITTER_FORMAT, StudyJitterFile, StudyJitterReport};

use crate::common::{typed, typed_text, zo};

fn eval(args: &[&str]) -> EvalReport {
    typed(&zo(&[
        &["eval", "--env", "Hopper-v4", "--policy", "builtin", "--seeds", "0..2", "--steps", "150"],
        args,
        &["--json"],
    ]
    .concat()))
}

/// The study's `--json`, checked against the `study.json` it wrote.
fn study(dir: &std::path::Path, threads: &str) -> StudyJitterReport {
    let report: StudyJitterReport = typed(&zo(&[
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
    ]));
    let file: StudyJitterFile = typed_text(&std::fs::read_to_string(dir.join("study.json")).unwrap());
    assert_eq!(
        (file.format.as_str(), file.steps, &file.env, &file.seeds),
        (STUDY_JITTER_FORMAT, 150, &report.env, &report.seeds)
    );
    assert_eq!((&file.clean, &file.curves, &file.measured), (&report.clean, &report.curves, &report.measured));
    assert_eq!((report.study.as_str(), &report.out), ("jitter", &dir.to_path_buf()));
    report
}

#[test]
fn full_amplitude_is_the_jitter_baseline_and_threads_do_not_matter() {
    let dir = scratch_dir("study_jitter");
    let one = study(&dir, "1");
    let two = study(&scratch_dir("study_jitter_2"), "2");
    assert_eq!(one.curves, two.curves, "results depend on the thread count");
    let shapes: Vec<&str> = one.curves.iter().map(|c| c.shape.as_str()).collect();
    assert_eq!(shapes, ["random", "alternating", "delay"]);
    for (shape, attack) in [("random", "random-jitter"), ("alternating", "alternating-jitter")] {
        let eval = eval(&["--attack", attack]);
        let points = &one.curves.iter().find(|c| c.shape == shape).unwrap().points;
        assert_eq!(points.len(), 3, "s = 0, 0.5, 1");
        assert_eq!(points[2].scale, 1.0);
        assert_eq!(points[2].rewards, eval.per_seed, "{shape} at s = 1 differs from zo eval --attack {attack}");
    }
    assert_eq!(one.clean.rewards, eval(&[]).per_seed);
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
