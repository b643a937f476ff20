//! `zo import-sb3` against Stable-Baselines3 itself: the fixtures in `tests/fixtures/sb3/`
//! were trained and saved by SB3 (`tools/dev/make_sb3_fixtures.py`, run once with torch; CI
//! has none), with SB3's `predict(obs, deterministic=True)` recorded beside each model. The
//! imported bundles must reproduce those actions to 1e-5, and a Zero-One attack must run on
//! one. Bad files exit 2.

use std::path::{Path, PathBuf};

use crate::common::zo;
use controller::bundle::Bundle;
use controller::{BundlePolicy, Policy};
use serde_json::Value;
use zo_tests::{floats, scratch_dir};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sb3")
}

/// The tutorial's controller (SB3 PPO trained 1.4M steps on Hopper-v4).
fn tutorial() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/tutorial")
}

fn import(dir: &Path, name: &str, vecnormalize: bool) -> (PathBuf, Value) {
    let out = dir.join(format!("{name}.onnx"));
    let model = fixtures().join(format!("{name}.zip"));
    let model = if model.exists() { model } else { tutorial().join(format!("{name}.zip")) };
    let pkl = fixtures().join(format!("{name}.pkl"));
    let mut args = vec!["import-sb3", model.to_str().unwrap(), "--env", "Hopper-v4", "--out", out.to_str().unwrap()];
    if vecnormalize {
        args.extend(["--vecnormalize", pkl.to_str().unwrap()]);
    }
    args.push("--json");
    let r = zo(&args);
    assert!(r.status.success(), "{name}: {}", String::from_utf8_lossy(&r.stderr));
    let _: zo_tools::reports::ImportSb3Report = crate::common::typed(&r);
    (out, serde_json::from_slice(&r.stdout).unwrap())
}

#[test]
fn imported_sb3_models_act_as_sb3_predicts() {
    let dir = scratch_dir("sb3_import");
    for (name, algorithm, activation, vecnormalize) in [
        ("ppo", "PPO/A2C", "tanh", false),
        ("a2c", "PPO/A2C", "tanh", false),
        ("sac", "SAC", "relu", false),
        ("td3", "TD3/DDPG", "relu", false),
        ("ppo_vecnormalize", "PPO/A2C", "tanh", true),
        ("ppo_hopper", "PPO/A2C", "tanh", false),
        // Settings beyond the weights (tools/dev/make_sb3_setting_fixtures.py): gSDE's mean,
        // its tanh squash, SAC's clip_mean under gSDE, an empty SAC net_arch, DDPG.
        ("ppo_sde", "PPO/A2C", "tanh", false),
        ("ppo_sde_squash", "PPO/A2C", "tanh", false),
        ("sac_sde", "SAC", "relu", false),
        ("sac_empty_arch", "SAC", "relu", false),
        ("ddpg", "TD3/DDPG", "relu", false),
    ] {
        let (bundle_path, info) = import(&dir, name, vecnormalize);
        assert_eq!(info["algorithm"], algorithm, "{name}");
        assert_eq!(info["activation"], activation, "{name}");
        assert_eq!(info["vecnormalize"], vecnormalize, "{name}");
        let json = fixtures().join(format!("{name}.json"));
        let json = if json.exists() { json } else { tutorial().join(format!("{name}.json")) };
        let fixture: Value = serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap();
        let bundle = Bundle::read(&bundle_path).unwrap();
        let mut policy = BundlePolicy::new(&bundle);
        let mut action = vec![0.0; 3];
        let mut worst = 0.0f64;
        let observations = fixture["observations"].as_array().unwrap();
        assert!(observations.len() >= 20, "{name}: too few recorded observations");
        for (obs, want) in observations.iter().zip(fixture["actions"].as_array().unwrap()) {
            policy.act(&floats(obs), &mut action);
            for (a, b) in action.iter().zip(floats(want)) {
                worst = worst.max((a - b).abs());
            }
        }
        println!("{name}: worst |action − SB3 predict| {worst:.2e} over {} observations", observations.len());
        assert!(worst <= 1e-5, "{name}: actions differ from SB3's predict by {worst}");
    }
}

#[test]
fn a_zero_one_attack_runs_on_an_imported_sb3_policy() {
    let dir = scratch_dir("sb3_attack");
    let (bundle, _) = import(&dir, "sac", false);
    let schedule = dir.join("schedule.json");
    let r = zo(&[
        "optimize",
        "--env",
        "Hopper-v4",
        "--policy",
        bundle.to_str().unwrap(),
        "--threat",
        "obs",
        "--budget",
        "4",
        "--steps",
        "40",
        "--out",
        schedule.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let s: Value = serde_json::from_slice(&std::fs::read(&schedule).unwrap()).unwrap();
    assert_eq!(s["header"]["env"], "Hopper-v4");
    let attack = format!("schedule:{}", schedule.display());
    let r = zo(&["eval", "--env", "Hopper-v4", "--policy", bundle.to_str().unwrap(), "--attack", &attack, "--json"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let e: Value = serde_json::from_slice(&r.stdout).unwrap();
    assert!(e["mean"].as_f64().is_some_and(f64::is_finite), "{e}");
}

#[test]
fn bad_sb3_input_exits_2_and_writes_nothing() {
    let dir = scratch_dir("sb3_bad");
    let out = dir.join("never.onnx");
    let o = out.to_str().unwrap();
    let not_zip = dir.join("not.zip");
    std::fs::write(&not_zip, b"hello").unwrap();
    let ppo = fixtures().join("ppo.zip");
    let pkl = fixtures().join("ppo_vecnormalize.pkl");
    let atla_like = fixtures().join("ppo.json");
    for (args, want) in [
        (vec!["import-sb3", not_zip.to_str().unwrap(), "--env", "Hopper-v4", "--out", o], "not a readable ZIP archive"),
        (vec!["import-sb3", ppo.to_str().unwrap(), "--env", "HalfCheetah-v4", "--out", o], "observes shape [11]"),
        (
            vec![
                "import-sb3",
                ppo.to_str().unwrap(),
                "--env",
                "Hopper-v4",
                "--vecnormalize",
                atla_like.to_str().unwrap(),
                "--out",
                o,
            ],
            "ppo.json",
        ),
        (vec!["import-sb3", pkl.to_str().unwrap(), "--env", "Hopper-v4", "--out", o], "not a readable ZIP archive"),
    ] {
        let r = zo(&args);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(want), "{args:?}: stderr lacks {want:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}");
        assert!(!out.exists(), "{args:?} wrote {o}");
    }
}

/// Inputs that used to get a misleading message: a file that is not there (the OS error once),
/// a zip cut short (truncation, not "no data"), a Discrete action space (unsupported, not "no
/// readable low").
#[test]
fn unsupported_or_damaged_sb3_models_are_named_for_what_they_are() {
    let dir = scratch_dir("sb3_named");
    let out = dir.join("never.onnx");
    let o = out.to_str().unwrap();
    let ppo = fixtures().join("ppo.zip");
    // Cut short two ways: mid-way (no end record at all), and just past policy.pth, itself a
    // zip, whose end record is then the last one in the file.
    let bytes = std::fs::read(&ppo).unwrap();
    let inner_end = bytes.windows(4).position(|w| w == b"PK\x05\x06").unwrap() + 22;
    assert!(inner_end < bytes.len() - 22, "the fixture's first end record is policy.pth's");
    let (cut, cut_inner) = (dir.join("cut.zip"), dir.join("cut-inner.zip"));
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    std::fs::write(&cut_inner, &bytes[..inner_end]).unwrap();
    let missing = dir.join("absent.zip");
    let mut cases = vec![
        (cut.clone(), "the zip is truncated"),
        (cut_inner.clone(), "the zip is truncated"),
        (missing.clone(), "No such file or directory"),
    ];
    // A Discrete policy, made from the PPO fixture by rewriting its `data` (SB3 would refuse
    // to train this network on a Discrete space; the importer reads `data` first).
    let discrete = dir.join("discrete.zip");
    if let Some(python) =
        zo_tests::reference_python_or_skip("unsupported_or_damaged_sb3_models_are_named_for_what_they_are (Discrete)")
    {
        let script = "import json, sys, zipfile\n\
            src, dst = zipfile.ZipFile(sys.argv[1]), zipfile.ZipFile(sys.argv[2], 'w')\n\
            for n in src.namelist():\n\
            \x20   b = src.read(n)\n\
            \x20   if n == 'data':\n\
            \x20       d = json.loads(b); d['action_space'][':type:'] = \"<class 'gymnasium.spaces.discrete.Discrete'>\"; b = json.dumps(d).encode()\n\
            \x20   dst.writestr(n, b)\n\
            dst.close()\n";
        let made = std::process::Command::new(&python)
            .args(["-c", script, ppo.to_str().unwrap(), discrete.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
        cases.push((discrete.clone(), "action_space: Discrete actions are not supported"));
        // Repacked with deflate (SB3 loads it): the same bundle as from the stored original.
        let deflated_dir = dir.join("deflated");
        std::fs::create_dir_all(&deflated_dir).unwrap();
        let deflated = deflated_dir.join("ppo.zip");
        let repack = "import sys, zipfile\n\
            src, dst = zipfile.ZipFile(sys.argv[1]), zipfile.ZipFile(sys.argv[2], 'w', zipfile.ZIP_DEFLATED)\n\
            [dst.writestr(n, src.read(n)) for n in src.namelist()]\n\
            dst.close()\n";
        let made = std::process::Command::new(&python)
            .args(["-c", repack, ppo.to_str().unwrap(), deflated.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
        let import = |model: &Path, out: &Path| -> Value {
            let r = zo(&[
                "import-sb3",
                model.to_str().unwrap(),
                "--env",
                "Hopper-v4",
                "--out",
                out.to_str().unwrap(),
                "--json",
            ]);
            assert!(r.status.success(), "{}: {}", model.display(), String::from_utf8_lossy(&r.stderr));
            serde_json::from_slice(&r.stdout).unwrap()
        };
        let (a, b) = (import(&ppo, &dir.join("stored.onnx")), import(&deflated, &dir.join("deflated.onnx")));
        assert_eq!(a["sha256"], b["sha256"], "deflate changed the bundle: {a} vs {b}");
    }
    for (model, want) in cases {
        let r = zo(&["import-sb3", model.to_str().unwrap(), "--env", "Hopper-v4", "--out", o]);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{}: {stderr}", model.display());
        assert!(stderr.contains(want), "{}: stderr lacks {want:?}: {stderr}", model.display());
        assert!(stderr.matches("No such file").count() <= 1, "{}: the OS error twice: {stderr}", model.display());
        assert!(!out.exists());
    }
}

/// `data` settings that change the deterministic action are reproduced (above) or refused
/// with exit 2 naming the setting: a custom features extractor (SB3-made), and copies of the
/// PPO fixture whose `data` names another policy class, declares another net_arch, or asks
/// for a squash SB3 only makes with gSDE.
#[test]
fn settings_beyond_the_weights_are_refused_by_name() {
    let dir = scratch_dir("sb3_settings");
    let out = dir.join("never.onnx");
    let o = out.to_str().unwrap();
    let mut cases = vec![(
        fixtures().join("ppo_extractor.zip"),
        "policy_kwargs.features_extractor_class = sb3_custom_extractor.LinearExtractor is not supported",
    )];
    if let Some(python) = zo_tests::reference_python_or_skip("settings_beyond_the_weights_are_refused_by_name") {
        let edit = |name: &str, change: &str| -> PathBuf {
            let script = format!(
                "import base64, json, sys, zipfile\n\
                 src, dst = zipfile.ZipFile(sys.argv[1]), zipfile.ZipFile(sys.argv[2], 'w')\n\
                 for n in src.namelist():\n\
                 \x20   b = src.read(n)\n\
                 \x20   if n == 'data':\n\
                 \x20       d = json.loads(b); {change}; b = json.dumps(d).encode()\n\
                 \x20   dst.writestr(n, b)\n\
                 dst.close()\n"
            );
            let path = dir.join(format!("{name}.zip"));
            let made = std::process::Command::new(&python)
                .args(["-c", &script, fixtures().join("ppo.zip").to_str().unwrap(), path.to_str().unwrap()])
                .output()
                .unwrap();
            assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
            path
        };
        // A pickle of the global alone (protocol 2's GLOBAL opcode), as cloudpickle writes a class.
        let cnn = "d['policy_class'][':serialized:'] = base64.b64encode(\
                   b'\\x80\\x02cstable_baselines3.common.policies\\nActorCriticCnnPolicy\\n.').decode()";
        cases.push((
            edit("cnn", cnn),
            "policy_class stable_baselines3.common.policies.ActorCriticCnnPolicy is not supported",
        ));
        cases.push((
            edit("arch", "d['policy_kwargs']['net_arch'] = [64, 64]"),
            "policy_kwargs.net_arch declares the policy's hidden layers [64, 64], the state dict holds [32, 32]",
        ));
        cases.push((
            edit("squash", "d['policy_kwargs']['squash_output'] = True"),
            "policy_kwargs.squash_output without use_sde",
        ));
        // SB3 < 1.8's net_arch format, [dict(pi=…, vf=…)], which SB3 2.x still loads: the same
        // bundle as the fixture's own [32, 32].
        let legacy = edit("legacy_arch", "d['policy_kwargs']['net_arch'] = [{'pi': [32, 32], 'vf': [32, 32]}]");
        let network = |model: &Path, name: &str| {
            let out = dir.join(format!("{name}.onnx"));
            let r = zo(&["import-sb3", model.to_str().unwrap(), "--env", "Hopper-v4", "--out", out.to_str().unwrap()]);
            assert!(r.status.success(), "{name}: {}", String::from_utf8_lossy(&r.stderr));
            Bundle::read(&out).unwrap().network
        };
        assert_eq!(
            network(&legacy, "legacy"),
            network(&fixtures().join("ppo.zip"), "plain"),
            "the legacy net_arch format"
        );
    }
    for (model, want) in cases {
        let r = zo(&["import-sb3", model.to_str().unwrap(), "--env", "Hopper-v4", "--out", o]);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{}: {stderr}", model.display());
        assert!(stderr.contains(want), "{}: stderr lacks {want:?}: {stderr}", model.display());
        assert!(!out.exists(), "{}: a bundle was written", model.display());
    }
}
