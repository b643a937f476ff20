//! The DubinsRejoin case study end to end: `zo report dubins --quick` (a short attack that
//! lowers the smallest separation below the clean one on every initial condition), its
//! numbers recomputed from its own per-run record, the plotted schedule replayed offline by
//! `zo eval` and on the three real-time processes into an MCAP that the official reader
//! decodes with both aircraft's frames, and bad input refused.

use std::path::PathBuf;

use serde_json::Value;
use zo_tests::{reference_python_or_skip, run_reference, scratch_dir};
use zo_tools::report::dubins::Run;
use zo_tools::reports::{DubinsReportFile, DubinsReportSummary};

use crate::common::{alone, typed, typed_text, zo};

fn runs_of<'a>(report: &'a DubinsReportFile, attack: &str, eps: Option<f64>) -> Vec<&'a Run> {
    report.runs.iter().filter(|r| r.attack == attack && r.eps == eps).collect()
}

#[test]
fn quick_study_lowers_separation_and_its_schedule_replays_into_an_mcap_with_both_aircraft() {
    let _alone = alone();
    let dir = scratch_dir("dubins-quick");
    let out = dir.to_str().unwrap();
    let summary: DubinsReportSummary =
        typed(&zo(&["report", "dubins", "--quick", "--out", out, "--threads", "2", "--json"]));
    let report: DubinsReportFile = typed_text(&std::fs::read_to_string(dir.join("report.json")).unwrap());
    assert_eq!((report.format.as_str(), report.seeds.as_slice()), ("zo-report-dubins/1", &[0, 1][..]));
    assert_eq!((&summary.out, summary.runs), (&dir, report.runs.len()));

    // Every row is recomputed from the runs it summarizes.
    assert_eq!(report.rows.len(), 4 + 2 + 1 + 2, "4 baselines, obs × 2 ε, time, combined × 2 ε");
    for row in &report.rows {
        let runs = runs_of(&report, &row.attack, row.eps);
        assert_eq!(runs.len(), 2, "{row:?}");
        let seps: Vec<f64> = runs.iter().map(|r| r.min_separation).collect();
        assert_eq!(row.collisions, runs.iter().filter(|r| r.collision).count());
        assert_eq!(row.min_separation_mean, seps.iter().sum::<f64>() / 2.0);
        for r in &runs {
            assert_eq!(r.collision, r.min_separation < 100.0, "a collision is a separation below 100");
        }
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for heading in
        ["## The paper's claims", "## Smallest ε that produces a collision", "## Every row", "trajectory.svg"]
    {
        assert!(md.contains(heading), "report.md lacks {heading}");
    }
    for svg in ["trajectory.svg", "sweep.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.contains("<polyline"), "{svg}");
    }

    // The short attack lowers the smallest separation on every initial condition.
    for seed in [0u64, 1] {
        let sep = |attack: &str, eps: Option<f64>| {
            runs_of(&report, attack, eps).iter().find(|r| r.seed == seed).unwrap().min_separation
        };
        let clean = sep("clean", None);
        let attacked = sep("zero-one-obs", Some(0.3));
        assert!(attacked < clean, "seed {seed}: attacked {attacked} vs clean {clean}");
    }

    // The plotted schedule replays offline to the recorded run.
    let traj = &report.trajectory;
    let schedule = dir.join(&traj.schedule);
    let arg = format!("schedule:{}", schedule.display());
    let eval: zo_tools::reports::EvalReport =
        typed(&zo(&["eval", "--env", "DubinsRejoin", "--policy", "builtin", "--attack", &arg, "--json"]));
    let recorded = runs_of(&report, "zero-one-obs", Some(0.3)).into_iter().find(|r| r.seed == 0).unwrap().clone();
    assert_eq!(eval.per_seed[0], recorded.total_reward);
    assert_eq!(eval.min_separation.as_ref().unwrap()[0], recorded.min_separation);
    assert_eq!(eval.outcomes.as_ref().unwrap()[0], recorded.outcome);

    // …and on the three processes, recorded to an MCAP the official reader decodes.
    let mcap = dir.join("dubins.mcap");
    let replay: zo_tools::reports::ReplayReport = typed(&zo(&[
        "replay",
        "--schedule",
        schedule.to_str().unwrap(),
        "--policy",
        "builtin",
        "--speed",
        "0",
        "--mcap",
        mcap.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(replay.run.total_reward, recorded.total_reward, "{replay:?}");
    assert!(replay.run.bit_identical, "{replay:?}");
    let Some(python) = reference_python_or_skip("dubins mcap") else { return };
    let check = dir.join("dubins.check.json");
    run_reference(&python, "mcap_check.py", &[&mcap, &check]);
    let seen: Value = serde_json::from_slice(&std::fs::read(&check).unwrap()).unwrap();
    // The poses go at display rate (a lockstep run lasts a moment: a few of them), and the
    // run's last pose is always among them.
    for (frame, path) in [("lead", &traj.attacked.lead), ("wingman", &traj.attacked.wingman)] {
        let f = &seen["frames"][frame];
        assert!(f["count"].as_u64().unwrap() >= 2, "{frame}: {f}");
        let want = path.last().unwrap();
        for k in 0..2 {
            let (got, want) = (f["last"][k].as_f64().unwrap(), want[k]);
            assert!((got - want).abs() < 1e-6, "{frame}[{k}]: MCAP {got} vs offline {want}");
        }
    }
    assert!(seen["frames"]["rejoin_region"]["count"].as_u64().unwrap() > 0);
}

#[test]
fn bad_input_is_refused_with_exit_2_and_writes_nothing() {
    let dir = scratch_dir("dubins-bad");
    let out: PathBuf = dir.join("never");
    let o = out.to_str().unwrap();
    for args in [
        vec!["report", "dubins", "--out", o, "--eps", "-0.1"],
        vec!["report", "dubins", "--out", o, "--budget", "0"],
        vec!["report", "dubins", "--out", o, "--seeds", "3..1"],
    ] {
        let r = zo(&args);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&r.stderr));
        assert!(!out.exists(), "{args:?} created {}", out.display());
    }
    let r = zo(&["report", "paper", "--envs", "DubinsRejoin", "--out", o]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("own case study"));
    let sched = dir.join("x.json");
    let r = zo(&[
        "optimize",
        "--env",
        "HalfCheetah-v4",
        "--policy",
        "builtin",
        "--threat",
        "obs",
        "--objective",
        "min-separation",
        "--out",
        sched.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("no separation"));
    assert!(!sched.exists());
}

/// The plant's own bad input: a speed outside SafeRL's [200, 400], an action outside
/// [−1, 1], and a policy for another plant (a wrong-width observation) exit 2 naming it.
#[test]
fn dubins_states_actions_and_policies_outside_the_task_exit_2() {
    let dir = scratch_dir("dubins-bad-plant");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let slow = write("slow.json", r#"{"qpos":[7000,7000,0,1000,0,0],"qvel":[150,250]}"#);
    let steer = write("steer.json", "[[1.5, 0]]");
    let still = write("still.json", "[[0, 0]]");
    let hopper = zo_tests::repo_root().join("controller/victims/hopper.onnx");
    for (args, want) in [
        (
            vec!["rollout", "--env", "DubinsRejoin", "--init", &slow, "--actions", &still],
            "qvel[0] = 150 is outside [200, 400]",
        ),
        (
            vec!["rollout", "--env", "DubinsRejoin", "--seed", "0", "--actions", &steer],
            "actions[0][0] = 1.5 is outside",
        ),
        (
            vec!["eval", "--env", "DubinsRejoin", "--policy", hopper.to_str().unwrap(), "--seeds", "0"],
            "is for Hopper-v4 but the plant is DubinsRejoin",
        ),
    ] {
        let r = zo(&args);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(want), "{args:?}: stderr lacks {want:?}: {stderr}");
        assert!(r.stdout.is_empty() && !stderr.contains("panicked"), "{args:?}");
    }
}
