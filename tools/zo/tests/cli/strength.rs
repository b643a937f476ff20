//! `zo report strength` as a user runs it on the built-in cheetah: every number of the table
//! is its run's schedule replayed by `zo eval`, a second run reuses the records (and reruns
//! a configuration whose flags changed), and bad configurations exit 2 before any episode.

use std::path::Path;
use std::process::Output;

use zo_tests::scratch_dir;
use zo_tools::reports::{EvalReport, StrengthReference, StrengthStudy};

use crate::common::{typed, typed_text, zo};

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
    let summary: StrengthStudy = typed_text(&std::fs::read_to_string(dir.join("study.json")).unwrap());
    assert_eq!(summary.configurations.len(), 2);
    assert_eq!(summary.references, [StrengthReference { name: "goal".into(), value: -5.0 }]);
    let table = std::fs::read_to_string(dir.join("STUDY.md")).unwrap();
    for c in &summary.configurations {
        assert_eq!((c.n, c.runs.len()), (2, 2));
        let mean = c.runs.iter().map(|r| r.total_reward).sum::<f64>() / 2.0;
        assert_eq!(c.mean.unwrap().to_bits(), mean.to_bits());
        assert!(table.contains(&format!("| {} | `", c.label)));
        for r in &c.runs {
            // The record's reward is its schedule's, replayed by the evaluator.
            let schedule = dir.join("schedules").join(format!("{}-seed{}.json", c.label, r.seed));
            let attack = format!("schedule:{}", schedule.display());
            let e: EvalReport =
                typed(&zo(&["eval", "--env", "HalfCheetah-v4", "--policy", "builtin", "--attack", &attack, "--json"]));
            assert_eq!(e.mean.to_bits(), r.total_reward.to_bits());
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

    // With every record there, `--json` prints the study.json it rewrites.
    let all = [CEM, changed].map(|c| ["--config", c]).concat();
    let base = ["report", "strength", "--policy", "builtin", "--out", dir.to_str().unwrap(), "--seeds", "0..2"];
    let printed: StrengthStudy = typed(&zo(&[&base[..], &all, &["--json"]].concat()));
    let file: StrengthStudy = typed_text(&std::fs::read_to_string(dir.join("study.json")).unwrap());
    assert_eq!((printed.configurations.iter().map(|c| c.n).collect::<Vec<_>>(), &printed), (vec![3, 3], &file));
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

/// A Hopper configuration without `--tau` screens τ = 20 and 300, and its record keeps them: a
/// record whose screen differs from what the same flags resolve to now (one made before the
/// screen existed: no τs kept) runs again; the unchanged one is reused.
#[test]
fn a_record_is_rerun_when_the_flags_now_screen_other_partition_lengths() {
    let dir = scratch_dir("strength_screen_taus");
    let run = || {
        let mut args = vec!["report", "strength", "--env", "Hopper-v4", "--policy", "builtin"];
        args.extend(["--out", dir.to_str().unwrap(), "--seeds", "0..1"]);
        args.extend(["--config", "auto=--threat obs --budget 3 --steps 6"]);
        ok(&zo(&args))
    };
    assert!(run().contains("2 to run, 0 already done"));
    let record = dir.join("runs/auto/seed0.json");
    let mut r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&record).unwrap()).unwrap();
    assert_eq!(r["screened_taus"], serde_json::json!([20, 300]), "{r}");
    let schedule: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("schedules/auto-seed0.json")).unwrap()).unwrap();
    assert_eq!(r["kept_tau"], schedule["header"]["search"]["tau"], "the kept episode's τ: {r}");
    r.as_object_mut().unwrap().remove("screened_taus");
    std::fs::write(&record, serde_json::to_string(&r).unwrap()).unwrap();
    let said = run();
    assert!(said.contains("1 to run, 1 already done"), "{said}");
    assert!(said.contains("auto seed 0: its flags, victim or episode length changed"), "{said}");
    let again: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&record).unwrap()).unwrap();
    assert_eq!(again["screened_taus"], serde_json::json!([20, 300]));
}
