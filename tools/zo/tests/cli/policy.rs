//! `zo import-atla`, `zo eval` and `zo rollout --policy` as a user runs them.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common::zo;
use controller::bundle::Bundle;
use prost::Message;
use zo_tests::{atla_dir_or_skip, scratch_dir};
use zo_tools::reports::{EvalReport, RolloutReport};

/// A command's `--json`, read into its typed report.
fn ok_json<T: serde::de::DeserializeOwned + serde::Serialize>(out: Output) -> T {
    crate::common::typed(&out)
}

fn import(dir: &Path, checkpoint: &Path, env: &str, out: &str) -> PathBuf {
    let path = dir.join(out);
    let info: zo_tools::reports::ImportAtlaReport = crate::common::typed(&zo(&[
        "import-atla",
        checkpoint.to_str().unwrap(),
        "--env",
        env,
        "--out",
        path.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(info.env, env);
    assert_eq!(info.bundle, path);
    path
}

#[test]
fn imported_bundles_evaluate_and_drive_rollouts() {
    let Some(atla) = atla_dir_or_skip("imported_bundles_evaluate_and_drive_rollouts") else { return };
    let dir = scratch_dir("policy_cli");
    let victim = import(&dir, &atla.join("PPO/model-ppo-halfcheetah.model"), "HalfCheetah-v4", "hc.onnx");
    let adversary = import(&dir, &atla.join("PPO/attack-ppo-halfcheetah.model"), "HalfCheetah-v4", "hc-adv.onnx");
    let lstm = import(&dir, &atla.join("ATLA-LSTM-SAPPO/model-atla-lstm-sappo-hopper.model"), "Hopper-v4", "hop.onnx");
    let (v, a, l) = (victim.to_str().unwrap(), adversary.to_str().unwrap(), lstm.to_str().unwrap());

    let clean: EvalReport =
        ok_json(zo(&["eval", "--env", "HalfCheetah-v4", "--policy", v, "--seeds", "0..1", "--json"]));
    assert_eq!((clean.seeds.as_slice(), clean.eps), (&[0, 1][..], None));
    assert!(clean.mean > 6000.0, "{clean:?}");
    let attacked: EvalReport = ok_json(zo(&[
        "eval",
        "--env",
        "HalfCheetah-v4",
        "--policy",
        v,
        "--seeds",
        "0..1",
        "--attack",
        &format!("zhang:{a}"),
        "--json",
    ]));
    assert_eq!(attacked.eps, Some(0.15), "the paper's ε is the default");
    assert!(attacked.mean < 0.0, "{attacked:?}");
    let noisy: EvalReport = ok_json(zo(&[
        "eval",
        "--env",
        "HalfCheetah-v4",
        "--policy",
        v,
        "--seeds",
        "0",
        "--attack",
        "random-obs",
        "--json",
    ]));
    assert!(noisy.mean != clean.per_seed[0]);

    // eval's episode and rollout --policy's are the same episode.
    let rollout: RolloutReport =
        ok_json(zo(&["rollout", "--env", "HalfCheetah-v4", "--seed", "1", "--policy", v, "--json"]));
    assert_eq!(rollout.total_reward.to_bits(), clean.per_seed[1].to_bits());
    let recurrent: RolloutReport =
        ok_json(zo(&["rollout", "--env", "Hopper-v4", "--seed", "0", "--policy", l, "--steps", "300", "--json"]));
    assert_eq!(recurrent.steps, 300, "the LSTM Hopper victim stands for 300 steps");
}

#[test]
fn bad_bundles_exit_2_with_reasons() {
    let dir = scratch_dir("policy_cli_bad");
    let garbled = dir.join("garbled.onnx");
    std::fs::write(&garbled, b"\x08\x07garbage").unwrap();
    let missing = dir.join("missing.onnx");
    // A real bundle built here (no ATLA files needed), then variants of it.
    let net = controller::bundle::Network {
        pad: vec![],
        layers: vec![controller::bundle::Layer::Dense {
            inputs: 17,
            outputs: 6,
            weight: vec![0.01; 102],
            bias: vec![0.0; 6],
            activation: controller::bundle::Activation::Tanh,
        }],
    };
    let meta = |env: &str| controller::bundle::BundleMeta {
        role: controller::bundle::Role::Victim,
        env: env.into(),
        normalizer: controller::bundle::Normalizer { mean: vec![0.0; 17], std: vec![1.0; 17], eps: 1e-8, clip: 10.0 },
        action_low: vec![-1.0; 6],
        action_high: vec![1.0; 6],
        source: "test".into(),
    };
    let good = Bundle::new(meta("HalfCheetah-v4"), net.clone()).unwrap();
    let good_path = dir.join("good.onnx");
    good.write(&good_path).unwrap();
    let wide_path = dir.join("wide.onnx");
    Bundle::new(meta("Hopper-v4"), net).unwrap().write(&wide_path).unwrap();
    let mut bare = tract_onnx::pb::ModelProto::decode(&good.bytes[..]).unwrap();
    bare.metadata_props.clear();
    let bare_path = dir.join("bare.onnx");
    std::fs::write(&bare_path, bare.encode_to_vec()).unwrap();

    let p = |x: &Path| x.to_str().unwrap().to_string();
    // `zo eval --env ENV --policy BUNDLE EXTRA…`
    let eval = |env: &str, policy: &Path, extra: &[&str]| -> Vec<String> {
        let mut args: Vec<String> = ["eval", "--env", env, "--policy"].map(String::from).to_vec();
        args.push(p(policy));
        args.extend(extra.iter().map(|s| s.to_string()));
        args
    };
    let zhang_victim = format!("zhang:{}", p(&good_path));
    let cases: Vec<(Vec<String>, &str)> = vec![
        (eval("HalfCheetah-v4", &missing, &[]), "cannot read policy bundle"),
        (eval("HalfCheetah-v4", &garbled, &[]), "not an ONNX model"),
        (eval("Hopper-v4", &good_path, &[]), "bundle is for HalfCheetah-v4 but the plant is Hopper-v4"),
        (eval("Hopper-v4", &wide_path, &[]), "input width is 17 but Hopper-v4 has 11"),
        (eval("HalfCheetah-v4", &bare_path, &[]), "metadata 'zo.format' is missing"),
        (eval("HalfCheetah-v4", &good_path, &["--eps", "0", "--attack", "random-obs"]), "must be a finite number > 0"),
        (eval("HalfCheetah-v4", &good_path, &["--attack", "pgd"]), "expected none, random-obs, zhang:"),
        (
            eval("HalfCheetah-v4", &good_path, &["--attack", &zhang_victim]),
            "is a victim bundle; this needs an adversary",
        ),
        (
            ["rollout", "--env", "HalfCheetah-v4", "--seed", "0", "--policy"]
                .map(String::from)
                .into_iter()
                .chain([p(&garbled)])
                .collect(),
            "not an ONNX model",
        ),
        (
            [
                "import-atla".to_string(),
                p(&garbled),
                "--env".into(),
                "HalfCheetah-v4".into(),
                "--out".into(),
                p(&dir.join("x.onnx")),
            ]
            .to_vec(),
            "import failed",
        ),
    ];
    for (args, want) in cases {
        let out = zo(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(want), "{args:?}: stderr lacks {want:?}: {stderr}");
        assert!(out.stdout.is_empty());
    }
    assert!(!dir.join("x.onnx").exists(), "a failed import wrote its output");
}

/// ARS training is deterministic: one seed, one bundle, whatever the thread count.
#[test]
fn training_is_bit_identical_across_thread_counts() {
    let dir = scratch_dir("train_threads");
    let train = |seed: &str, threads: &str| {
        let out = dir.join(format!("hop-{seed}-{threads}.onnx"));
        let args =
            ["train", "--env", "Hopper-v4", "--seed", seed, "--iterations", "3", "--directions", "4", "--top", "2"];
        let mut args: Vec<&str> = args.to_vec();
        let out_str = out.to_str().unwrap().to_string();
        args.extend(["--steps", "60", "--threads", threads, "--out", &out_str, "--json"]);
        let info: zo_tools::reports::TrainReport = crate::common::typed(&zo(&args));
        assert_eq!((info.iterations, info.training_returns.len()), (3, 3));
        (info.sha256, std::fs::read(&out).unwrap())
    };
    let (one, two) = (train("3", "1"), train("3", "2"));
    assert_eq!(one, two, "--threads 1 and --threads 2 trained different bundles");
    assert_ne!(one.0, train("4", "2").0, "another seed trained the same bundle");
}
