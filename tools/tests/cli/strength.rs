//! `zo report strength` as a user runs it on the built-in cheetah: every number of the table
//! is its run's schedule replayed by `zo eval`, a second run reuses the records (and reruns
//! a configuration whose flags changed), and bad configurations exit 2 before any episode.

use std::path::Path;
use std::process::Output;

use crate::common::zo;
use serde_json::Value;
use zo_tests::scratch_dir;

fn study(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["report", "strength", "--policy", "builtin", "--out", out.to_str().unwrap(), "--seeds", "0..1"];
    args.extend(extra);
    zo(&args)
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "zo report strength failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

const CEM: &str = "cem=--threat obs --budget 12 --tau 10 --steps 30";
const SRACOS: &str = "sracos=--threat obs --optimizer sracos --budget 12 --tau 10 --steps 30";

#[test]
fn a_study_records_every_seed_resumes_and_matches_replay() {
    let dir = scratch_dir("strength_study");
    let said = ok(&study(&dir, &["--config", CEM, "--config", SRACOS, "--reference", "goal=-5"]));
    assert!(said.contains("4 to run, 0 already done"), "{said}");
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("study.json")).unwrap()).unwrap();
    let configs = summary["configurations"].as_array().unwrap();
    assert_eq!(configs.len(), 2);
    let table = std::fs::read_to_string(dir.join("STUDY.md")).unwrap();
    for c in configs {
        let runs = c["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 2);
        let values: Vec<f64> = runs.iter().map(|r| r["total_reward"].as_f64().unwrap()).collect();
        let mean = values.iter().sum::<f64>() / 2.0;
        assert_eq!(c["mean"].as_f64().unwrap().to_bits(), mean.to_bits());
        assert!(table.contains(&format!("| {} | `", c["label"].as_str().unwrap())));
        for r in runs {
            // The record's reward is its schedule's, replayed by the evaluator.
            let label = c["label"].as_str().unwrap();
            let schedule = dir.join("schedules").join(format!("{label}-seed{}.json", r["seed"]));
            let attack = format!("schedule:{}", schedule.display());
            let e = zo(&["eval", "--env", "HalfCheetah-v4", "--policy", "builtin", "--attack", &attack, "--json"]);
            let e: Value = serde_json::from_slice(&e.stdout).expect("eval --json");
            assert_eq!(e["mean"].as_f64().unwrap().to_bits(), r["total_reward"].as_f64().unwrap().to_bits());
        }
    }
    let chart = std::fs::read_to_string(dir.join("study.svg")).unwrap();
    assert!(chart.starts_with("<svg") && chart.trim_end().ends_with("</svg>"));
    assert_eq!(chart.matches("<circle").count(), 4, "one point per run");
    assert!(chart.contains("goal (-5)"));

    // Again, with a third seed and one configuration's flags changed.
    let record = dir.join("runs/cem/seed0.json");
    let before = std::fs::read_to_string(&record).unwrap();
    let changed = "sracos=--threat obs --optimizer sracos --budget 12 --tau 10 --steps 30 --batch 3";
    let said = ok(&zo(&[
        "report",
        "strength",
        "--policy",
        "builtin",
        "--out",
        dir.to_str().unwrap(),
        "--seeds",
        "0..2",
        "--config",
        CEM,
        "--config",
        changed,
    ]));
    assert!(said.contains("4 to run, 2 already done"), "{said}");
    assert!(said.contains("sracos seed 0: its flags, victim or episode length changed"), "{said}");
    assert_eq!(std::fs::read_to_string(&record).unwrap(), before, "a reused record was rewritten");
}

#[test]
fn bad_configurations_exit_2_before_any_episode() {
    let dir = scratch_dir("strength_bad");
    let refused = |extra: &[&str], needle: &str| {
        let out = study(&dir.join("out"), extra);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{needle}: {stderr}");
        assert!(stderr.contains(needle), "message lacks {needle:?}: {stderr}");
        assert!(!dir.join("out/runs").exists(), "{needle}: the study started");
    };
    refused(&[], "no configurations");
    refused(&["--config", "just words"], "LABEL=FLAGS");
    refused(&["--config", "x=--threat obs --seed 3"], "--seed is set by the study");
    refused(&["--config", "x=--threat obs --budget 0"], "--budget");
    refused(&["--config", "x=--threat obs --cem-elite 2"], "--cem-elite 2");
    refused(&["--config", "x=--threat sideways"], "sideways");
    refused(&["--config", CEM, "--config", CEM], "given twice");
    refused(&["--config", CEM, "--reference", "goal=abc"], "not a number");
    let file = dir.join("configs.txt");
    std::fs::write(&file, "# a comment\n\nok = --threat obs\nbad line\n").unwrap();
    refused(&["--configs-file", file.to_str().unwrap()], "configs.txt:4");
}
