//! A user's own robot as a spec file, end to end through `zo`: train a victim on it, attack
//! it, replay the attack offline and on the three real-time processes (bit-identical, with
//! the robot's scene in the MCAP), import a Stable-Baselines3 policy for it; a changed spec
//! is refused by the replay, and bad specs exit 2 naming the field.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common::{alone, zo};
use serde_json::Value;
use zo_tests::scratch_dir;
use zo_tools::reports::{EvalReport, ImportSb3Report, OptimizeReport, ReplayReport, RolloutReport, TrainReport};

/// A command's `--json`, read into its typed report.
fn ok_json<T: serde::de::DeserializeOwned + serde::Serialize>(out: Output) -> T {
    crate::common::typed(&out)
}

/// A hopper of the user's own: gymnasium's MJCF copied beside the spec, its own name, a
/// taller healthy band and a default ε.
fn my_robot(dir: &Path) -> PathBuf {
    std::fs::copy(plant_sim::models_dir().join("hopper.xml"), dir.join("my_robot.xml")).unwrap();
    let spec = dir.join("my_robot.toml");
    std::fs::write(
        &spec,
        r#"name = "MyHopper"
mjcf = "my_robot.xml"
frame_skip = 4
observation = [{ of = "qpos[1:]" }, { of = "qvel", clip = 10.0 }]
reward = [{ forward_velocity = "qpos[0]" }, { constant = 1.0 }, { ctrl_cost = 1e-3 }]
healthy = [{ of = "qpos[1]", above = 0.6 }, { of = "qpos[2]", above = -0.3, below = 0.3 }]

[reset]
position_noise = 5e-3
velocity_noise = 5e-3

[attack]
eps = 0.075
"#,
    )
    .unwrap();
    spec
}

#[test]
fn a_spec_plant_trains_is_attacked_and_replays_bit_identically_in_real_time() {
    let _alone = alone();
    let dir = scratch_dir("spec_cli");
    let spec = my_robot(&dir);
    let s = spec.to_str().unwrap();
    let bundle = dir.join("victim.onnx");
    let b = bundle.to_str().unwrap();
    let trained: TrainReport =
        ok_json(zo(&["train", "--env", s, "--iterations", "3", "--directions", "4", "--out", b, "--json"]));
    assert_eq!(trained.env, "MyHopper");

    let schedule = dir.join("attack.json");
    let sched = schedule.to_str().unwrap();
    let out = zo(&[
        "optimize", "--env", s, "--policy", b, "--threat", "obs+time", "--budget", "4", "--steps", "40", "--out",
        sched, "--json",
    ]);
    let optimized: OptimizeReport = ok_json(out);
    let header: Value = serde_json::from_slice(&std::fs::read(&schedule).unwrap()).unwrap();
    let h = &header["header"];
    assert_eq!(h["env"], "MyHopper");
    assert_eq!(h["eps"], 0.075, "the spec's default ε");
    assert_eq!(h["search"]["objective"].as_str().unwrap(), "reward+failure(bonus=100)");
    assert_eq!(h["env_spec"]["path"].as_str().unwrap(), spec.canonicalize().unwrap().to_str().unwrap());
    assert_eq!(h["env_spec"]["sha256"].as_str().unwrap().len(), 64);

    let attack = format!("schedule:{sched}");
    let eval: EvalReport = ok_json(zo(&["eval", "--env", s, "--policy", b, "--attack", &attack, "--json"]));
    assert_eq!(eval.mean.to_bits(), optimized.total_reward.to_bits());

    // A spec plant screens no τ by default (Hopper's screen is the built-in's, measured on
    // the paper's victims); asked to, it does, and the kept episode replays to its total.
    let screened = dir.join("screened.json");
    let screen = |extra: &[&str]| -> (OptimizeReport, Value) {
        let mut args = vec!["optimize", "--env", s, "--policy", b, "--threat", "obs", "--budget", "3"];
        args.extend(["--steps", "12", "--out", screened.to_str().unwrap(), "--json"]);
        args.extend(extra);
        let report: OptimizeReport = ok_json(zo(&args));
        let file: Value = serde_json::from_slice(&std::fs::read(&screened).unwrap()).unwrap();
        (report, file["header"]["search"].clone())
    };
    let (_, plain) = screen(&[]);
    assert!(plain.get("screen").is_none(), "{plain}");
    let (report, search) = screen(&["--screen-taus", "5"]);
    let taus: Vec<u64> =
        search["screen"]["candidates"].as_array().unwrap().iter().map(|c| c["tau"].as_u64().unwrap()).collect();
    assert_eq!(taus, [20, 5], "{search}");
    assert!([5, 20].contains(&search["tau"].as_u64().unwrap()), "{search}");
    let attack = format!("schedule:{}", screened.display());
    let eval: EvalReport = ok_json(zo(&["eval", "--env", s, "--policy", b, "--attack", &attack, "--json"]));
    assert_eq!(eval.mean.to_bits(), report.total_reward.to_bits());

    let mcap = dir.join("replay.mcap");
    let replay: ReplayReport = ok_json(zo(&[
        "replay",
        "--schedule",
        sched,
        "--policy",
        b,
        "--speed",
        "0",
        "--mcap",
        mcap.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(replay.run.total_reward.to_bits(), optimized.total_reward.to_bits());
    assert!(replay.run.bit_identical, "{replay:?}");
    assert!(std::fs::metadata(&mcap).unwrap().len() > 1000);

    // The spec changes: its schedule no longer describes it.
    let text = std::fs::read_to_string(&spec).unwrap().replace("above = 0.6", "above = 0.5");
    std::fs::write(&spec, text).unwrap();
    let r = zo(&["replay", "--schedule", sched, "--policy", b, "--speed", "0"]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("changed since"), "{stderr}");
}

#[test]
fn an_sb3_policy_imports_for_a_spec_plant() {
    let dir = scratch_dir("spec_cli_sb3");
    let spec = my_robot(&dir);
    let out = dir.join("ppo.onnx");
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sb3/ppo.zip");
    let info: ImportSb3Report = ok_json(zo(&[
        "import-sb3",
        model.to_str().unwrap(),
        "--env",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(info.env, "MyHopper");
    let e: EvalReport =
        ok_json(zo(&["eval", "--env", spec.to_str().unwrap(), "--policy", out.to_str().unwrap(), "--json"]));
    assert!(e.mean.is_finite());
}

#[test]
fn bad_specs_exit_2_naming_the_field() {
    let dir = scratch_dir("spec_cli_bad");
    let spec = my_robot(&dir);
    let text = std::fs::read_to_string(&spec).unwrap();
    let variant = |name: &str, from: &str, to: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text.replace(from, to)).unwrap();
        p.to_str().unwrap().to_string()
    };
    let cases = [
        (variant("q.toml", "qpos[1:]", "qpos[1:40]"), "observation[0].of: `qpos[1:40]`: index 40 is out of range"),
        (variant("u.toml", "{ of = \"qvel\", clip = 10.0 }", "{ of = \"qacc\" }"), "unknown quantity `qacc`"),
        (variant("m.toml", "my_robot.xml", "missing.xml"), "mjcf: cannot read"),
        (variant("t.toml", "frame_skip = 4", "frame_skip = \"four\""), "frame_skip"),
        (dir.join("absent.toml").to_str().unwrap().to_string(), "cannot read it"),
    ];
    for (path, want) in cases {
        for args in [
            vec!["rollout", "--env", &path, "--seed", "0", "--random-actions", "0"],
            vec!["eval", "--env", &path, "--policy", "x.onnx"],
        ] {
            let r = zo(&args);
            let stderr = String::from_utf8_lossy(&r.stderr);
            assert_eq!(r.status.code(), Some(2), "{args:?}: {stderr}");
            assert!(stderr.contains(want), "{args:?}: stderr lacks {want:?}: {stderr}");
            assert!(!stderr.contains("panicked"), "{args:?}");
        }
    }
    // A model that does not compile is refused when the plant is built, also with exit 2.
    std::fs::write(dir.join("broken.xml"), "<mujoco><worldbody><body></mujoco>").unwrap();
    let broken = variant("b.toml", "my_robot.xml", "broken.xml");
    let r = zo(&["rollout", "--env", &broken, "--seed", "0", "--random-actions", "0"]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("mjcf: MuJoCo could not compile"), "{stderr}");
}

/// A spec's time_limit is the episode length every command runs unless --steps says
/// otherwise (gymnasium truncates Reacher at 50 steps and Pusher at 100).
#[test]
fn episodes_last_the_plants_time_limit_unless_steps_says_otherwise() {
    for (env, want) in [("Reacher-v4", 50), ("Pusher-v5", 100), ("Swimmer-v5", 1000)] {
        let run: RolloutReport =
            ok_json(zo(&["rollout", "--env", env, "--seed", "0", "--random-actions", "1", "--json"]));
        assert_eq!(run.steps, want, "{env}");
    }
    let run: RolloutReport = ok_json(zo(&[
        "rollout",
        "--env",
        "Pusher-v5",
        "--seed",
        "0",
        "--random-actions",
        "1",
        "--steps",
        "7",
        "--json",
    ]));
    assert_eq!(run.steps, 7);
}

#[test]
fn every_shipped_spec_is_named_in_the_help_of_every_command_that_takes_env() {
    let names: Vec<String> = plant_sim::spec::shipped().into_iter().map(|(n, _)| n).collect();
    assert!(names.len() >= 21, "{names:?}");
    for command in [&["rollout"][..], &["eval"], &["optimize"], &["live"], &["study", "jitter"], &["train"]] {
        let mut args = command.to_vec();
        args.push("--help");
        let out = crate::common::zo(&args);
        assert!(out.status.success(), "{command:?}");
        let help = String::from_utf8_lossy(&out.stdout);
        for name in names.iter().map(String::as_str).chain(["HalfCheetah-v4", "Ant-v4", "DubinsRejoin"]) {
            assert!(help.contains(name), "zo {} --help does not name {name}", command.join(" "));
        }
    }
}
