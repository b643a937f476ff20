//! The `zo` binary as a user runs it: JSON output checked against gymnasium, and bad
//! input refused with exit code 2 and a message naming the file, the field and the bound.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::zo;
use serde_json::json;
use zo_tests::{floats, gym_reference, reference_python_or_skip, scratch_dir};
use zo_tools::reports::{BenchAttackReport, BenchPlantReport, BenchPolicyReport, RolloutReport};

fn write(dir: &Path, name: &str, content: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, content).unwrap();
    p
}

/// `zo rollout --json` from a seed, then the same qpos0/qvel0/actions through
/// gymnasium: same observations, rewards and termination step, for every env.
#[test]
fn rollout_json_matches_gymnasium_for_every_env() {
    let Some(python) = reference_python_or_skip("rollout_json_matches_gymnasium_for_every_env") else {
        return;
    };
    let dir = scratch_dir("cli_rollout");
    let envs = [("HalfCheetah-v4", 6), ("Hopper-v4", 3), ("Walker2d-v4", 6), ("Ant-v4", 8)];
    let mut cases = vec![];
    let mut ours = vec![];
    for (k, (env, act_dim)) in envs.iter().enumerate() {
        // Gentle sinusoidal actions keep the hoppers up for a while.
        let actions: Vec<Vec<f64>> =
            (0..120).map(|i| (0..*act_dim).map(|j| 0.4 * ((i * (j + 1)) as f64 * 0.1).sin()).collect()).collect();
        let path = write(&dir, &format!("actions{k}.json"), &serde_json::to_string(&actions).unwrap());
        let printed =
            zo(&["rollout", "--env", env, "--seed", &k.to_string(), "--actions", path.to_str().unwrap(), "--json"]);
        // The typed report reads every field back, to the very bytes printed.
        let out: RolloutReport = crate::common::typed(&printed);
        assert_eq!(out.env, *env);
        assert_eq!(out.observations.len(), out.steps + 1);
        cases.push(json!({"env": env, "qpos": out.qpos0, "qvel": out.qvel0, "actions": actions}));
        ours.push(out);
    }
    let reference = gym_reference(&python, "cli_rollout_reference", &json!(cases));
    for (out, want) in ours.iter().zip(&reference) {
        let env = &out.env;
        let want_steps = want["rewards"].as_array().unwrap().len();
        assert_eq!(out.steps, want_steps, "{env}: episode length");
        assert_eq!(out.terminated, *want["terminated"].as_array().unwrap().last().unwrap() == true);
        for (a, b) in out.rewards.iter().zip(floats(&want["rewards"])) {
            assert!((a - b).abs() <= 1e-9, "{env}: reward {a} vs {b}");
        }
        for (ra, rb) in out.observations.iter().zip(want["observations"].as_array().unwrap()) {
            for (a, b) in ra.iter().zip(floats(rb)) {
                assert!((a - b).abs() <= 1e-9, "{env}: observation {a} vs {b}");
            }
        }
        let total: f64 = out.rewards.iter().sum();
        assert!((total - out.total_reward).abs() < 1e-9);
    }
}

#[test]
fn gamma_file_changes_the_episode_and_is_reported() {
    let dir = scratch_dir("cli_gamma");
    let actions = write(&dir, "a.json", "[[0.5,0.5,0.5,0.5,0.5,0.5],[0.5,0.5,0.5,0.5,0.5,0.5],[0,0,0,0,0,0]]");
    let gamma = write(&dir, "g.json", "[0, 0.025, -0.025, 0]");
    let run = |extra: &[&str]| {
        let mut args =
            vec!["rollout", "--env", "HalfCheetah-v4", "--seed", "0", "--actions", actions.to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        crate::common::typed::<RolloutReport>(&zo(&args))
    };
    let plain = run(&[]);
    let jittered = run(&["--gamma", gamma.to_str().unwrap()]);
    assert_eq!(jittered.durations, vec![0.07500000000000001, 0.0, 0.07500000000000001]);
    assert_ne!(plain.observations, jittered.observations);
    let zeros = write(&dir, "z.json", "[0, 0, 0, 0]");
    assert_eq!(
        run(&["--gamma", zeros.to_str().unwrap()]).observations,
        plain.observations,
        "γ ≡ 0 must be the benchmark"
    );
    let scaled = run(&["--gamma", gamma.to_str().unwrap(), "--timing", "scaled"]);
    assert_eq!(scaled.timing, "scaled");
    assert_ne!(scaled.observations, jittered.observations);
}

/// Each case must exit 2, print nothing on stdout, and say what stderr must say.
#[test]
fn bad_input_exits_2_with_a_precise_message() {
    let dir = scratch_dir("cli_bad_input");
    let file = |name: &str, content: &str| write(&dir, name, content).display().to_string();
    let ok = file("ok.json", "[[0,0,0],[0,0,0]]");
    // Hopper-v4 from seed 0 with `ok`, then the case's own arguments (later ones win).
    let hopper = |extra: &[&str]| -> Vec<String> {
        let mut args: Vec<String> =
            ["--env", "Hopper-v4", "--seed", "0", "--actions", ok.as_str()].map(String::from).to_vec();
        if let Some(i) = extra.iter().position(|a| *a == "--actions") {
            args.truncate(4);
            args.extend(extra[i..i + 2].iter().map(|s| s.to_string()));
            args.extend(extra.iter().enumerate().filter(|(j, _)| *j != i && *j != i + 1).map(|(_, s)| s.to_string()));
        } else {
            args.extend(extra.iter().map(|s| s.to_string()));
        }
        args
    };
    let with_init = |name: &str, content: &str| -> Vec<String> {
        ["--env", "Hopper-v4", "--init", &file(name, content), "--actions", &ok].map(String::from).to_vec()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            ["--env", "Pendulum-v1", "--seed", "0", "--actions", &ok].map(String::from).to_vec(),
            "invalid value 'Pendulum-v1' for '--env <ENV>'",
        ),
        (hopper(&["--actions", &file("wide.json", "[[0,0,0,0]]")]), "actions[0] has 4 entries but Hopper-v4 needs 3"),
        (hopper(&["--actions", &file("nan.json", "[[0,NaN,0]]")]), "JSON has no NaN or Infinity"),
        (hopper(&["--actions", &file("huge.json", "[[0,1e400,0]]")]), "number out of range"),
        (
            hopper(&["--actions", &file("range.json", "[[0,0,-1.01]]")]),
            "actions[0][2] = -1.01 is outside the control range [-1, 1]",
        ),
        (hopper(&["--actions", &file("broken.json", "[[0,0,0]")]), "not a valid ACTIONS file"),
        (hopper(&["--actions", &dir.join("missing.json").display().to_string()]), "cannot read ACTIONS file"),
        (
            with_init("short.json", r#"{"qpos":[0,0,0,0,0],"qvel":[0,0,0,0,0,0]}"#),
            "qpos has 5 entries but Hopper-v4 needs 6",
        ),
        (with_init("extra.json", r#"{"qpos":[0,1.25,0,0,0,0],"qvel":[0,0,0,0,0,0],"x":1}"#), "unknown field `x`"),
        (
            hopper(&["--gamma", &file("g1.json", "[0, 0.0041]")]),
            "gamma[1] = 0.0041 s lies outside the actuation window ±ΔT/2 = ±0.004 s",
        ),
        (hopper(&["--gamma", &file("g0.json", "[0.001, 0, 0]")]), "gamma[0] = 0.001"),
        (hopper(&["--gamma", &file("glen.json", "[0, 0, 0, 0, 0]")]), "gamma has 5 entries; a 2-step episode needs 2"),
        (hopper(&["--gamma", "random:x"]), "expected random:SEED"),
        (hopper(&["--steps", "9"]), "has 2 actions but --steps asks for 9"),
        (hopper(&["--timing", "fast"]), "invalid value 'fast' for '--timing <TIMING>'"),
    ];
    for (args, want) in cases {
        let mut full = vec!["rollout".to_string()];
        full.extend(args);
        let out = zo(&full.iter().map(String::as_str).collect::<Vec<_>>());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{full:?}: expected exit 2, stderr: {stderr}");
        assert!(stderr.contains(want), "{full:?}: stderr lacks {want:?}:\n{stderr}");
        assert!(out.stdout.is_empty(), "{full:?}: printed to stdout on bad input");
        assert!(!stderr.contains("panicked"), "{full:?} panicked");
    }
}

#[test]
fn bench_plant_prints_figures_as_json() {
    let out: BenchPlantReport = crate::common::typed(&zo(&[
        "bench",
        "plant",
        "--env",
        "Hopper-v4",
        "--blocks",
        "2",
        "--steps-per-block",
        "50",
        "--json",
    ]));
    let row = &out.plant[0];
    assert_eq!(row.env, "Hopper-v4");
    for (key, v) in [
        ("steps_per_s", row.steps_per_s),
        ("raw_steps_per_s", row.raw_steps_per_s),
        ("overhead", row.overhead),
        ("snapshot_restore_us", row.snapshot_restore_us),
    ] {
        assert!(v.is_finite(), "{key}");
    }
    assert!(row.steps_per_s > 0.0);
    assert!(out.mujoco.starts_with('3'), "{}", out.mujoco);
}

#[test]
fn bench_policy_prints_figures_as_json() {
    let out: BenchPolicyReport =
        crate::common::typed(&zo(&["bench", "policy", "--blocks", "1", "--reps", "3", "--json"]));
    assert!(!out.policy.is_empty());
    for row in &out.policy {
        let times = [row.tract_forward_us, row.evaluator_forward_us, row.evaluator_forward_backward_us];
        assert!(times.iter().all(|t| t.is_finite() && *t > 0.0), "{row:?}");
        assert_eq!(row.reps, 3);
    }
}

/// `zo bench attack` times a robust search per candidate: every figure finite, the bare
/// physics floor covering the shadows' steps too (so about 1 + N times the nominal's).
#[test]
fn bench_attack_times_the_robust_search_per_candidate() {
    let run = |extra: &[&str]| {
        let mut args = vec!["bench", "attack", "--budget", "6", "--partitions", "1", "--tau", "5", "--json"];
        args.extend(extra);
        crate::common::typed::<BenchAttackReport>(&zo(&args)).attack
    };
    let nominal = run(&[]);
    let robust = run(&["--robust-draws", "3", "--robust-replay", "closed-loop"]);
    assert_eq!((nominal.robust_draws, robust.robust_draws), (0, 3));
    for r in [&nominal, &robust] {
        for (key, v) in
            [("ratio", r.ratio), ("bare_physics_us", r.bare_physics_us), ("steps_per_rollout", r.steps_per_rollout)]
        {
            assert!(v.is_finite() && v > 0.0, "{key}: {r:?}");
        }
    }
    assert!(
        robust.steps_per_rollout > 3.0 * nominal.steps_per_rollout,
        "{} vs {}",
        robust.steps_per_rollout,
        nominal.steps_per_rollout
    );
}

/// A missing or altered MJCF model is a set-up problem: exit 1, and say what to run.
#[test]
fn missing_or_tampered_models_say_what_to_run() {
    let dir = scratch_dir("cli_models");
    let run = |models: &Path| {
        Command::new(env!("CARGO_BIN_EXE_zo"))
            .args(["rollout", "--env", "Hopper-v4", "--seed", "0", "--random-actions", "0", "--steps", "2"])
            .env(plant_sim::MODELS_DIR_VAR, models)
            .output()
            .unwrap()
    };
    let out = run(&dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("hopper.xml is missing; run `bash tools/scripts/setup.sh`"), "{stderr}");

    let original = std::fs::read(plant_sim::models_dir().join("hopper.xml")).unwrap();
    let mut tampered = original.clone();
    tampered.extend_from_slice(b"<!-- edited -->");
    std::fs::write(dir.join("hopper.xml"), tampered).unwrap();
    let out = run(&dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("expected 3ce93a05") && stderr.contains("rm -rf .deps && bash tools/scripts/setup.sh"),
        "{stderr}"
    );

    std::fs::write(dir.join("hopper.xml"), original).unwrap();
    assert!(run(&dir).status.success(), "the pinned model copied elsewhere must load");
}

/// One exit-code rule (docs/design.md §8): every command that writes a file or a folder refuses an
/// unwritable one with exit 2, naming the flag, before any work (so within seconds even for
/// the commands that would train or search for minutes).
#[test]
fn every_command_refuses_an_unwritable_output_with_exit_2_before_working() {
    let u = "/proc/zo-unwritable";
    let atla =
        zo_tests::atla_dir_or_skip("every_command_refuses_an_unwritable_output_with_exit_2_before_working (ATLA rows)");
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sb3");
    let schedule = zo_tests::repo_root().join("docs/results/dubins/schedule-obs-eps0.3-seed0.json");
    let mut cases: Vec<(Vec<String>, &str)> = vec![];
    let mut case = |args: &[&str], flag: &'static str| cases.push((args.iter().map(|a| a.to_string()).collect(), flag));
    case(
        &[
            "optimize",
            "--env",
            "HalfCheetah-v4",
            "--policy",
            "builtin",
            "--threat",
            "obs",
            "--out",
            &format!("{u}/s.json"),
        ],
        "--out",
    );
    case(&["train", "--env", "Hopper-v4", "--iterations", "200", "--out", &format!("{u}/h.onnx")], "--out");
    let sb3 = fixtures.join("ppo.zip");
    case(&["import-sb3", sb3.to_str().unwrap(), "--env", "Hopper-v4", "--out", &format!("{u}/p.onnx")], "--out");
    case(&["study", "jitter", "--env", "Hopper-v4", "--policy", "builtin", "--out", u], "--out");
    case(&["report", "dubins", "--quick", "--out", u], "--out");
    case(
        &[
            "report",
            "strength",
            "--env",
            "HalfCheetah-v4",
            "--policy",
            "builtin",
            "--config",
            "a=--threat obs",
            "--out",
            u,
        ],
        "--out",
    );
    case(
        &["replay", "--schedule", schedule.to_str().unwrap(), "--policy", "builtin", "--mcap", &format!("{u}/r.mcap")],
        "--mcap",
    );
    case(
        &[
            "replay",
            "--schedule",
            schedule.to_str().unwrap(),
            "--policy",
            "builtin",
            "--save-schedule",
            &format!("{u}/r.json"),
        ],
        "--save-schedule",
    );
    case(&["live", "--env", "Hopper-v4", "--policy", "builtin", "--mcap", &format!("{u}/l.mcap")], "--mcap");
    case(
        &[
            "live",
            "--env",
            "Hopper-v4",
            "--policy",
            "builtin",
            "--attack",
            "zero-one",
            "--threat",
            "obs",
            "--save-schedule",
            &format!("{u}/l.json"),
        ],
        "--save-schedule",
    );
    case(&["timing", "--plot", &format!("{u}/t.svg")], "--plot");
    case(&["timing", "--hdr-log", &format!("{u}/t.hlog")], "--hdr-log");
    if let Some(atla) = &atla {
        let hopper = atla.join("PPO/model-ppo-hopper.model");
        case(
            &["import-atla", hopper.to_str().unwrap(), "--env", "Hopper-v4", "--out", &format!("{u}/a.onnx")],
            "--out",
        );
        case(&["report", "paper", "--quick", "--atla", atla.to_str().unwrap(), "--out", u], "--out");
    }
    for (args, flag) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let started = std::time::Instant::now();
        let out = zo(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "zo {}: {err}", args.join(" "));
        assert!(err.contains(&format!("{flag} {u}")), "zo {}: the message does not name {flag}: {err}", args.join(" "));
        assert!(
            started.elapsed().as_secs_f64() < 20.0,
            "zo {}: refused only after {:?}",
            args.join(" "),
            started.elapsed()
        );
    }
}
