//! The torch-free checkpoint reader (`controller::checkpoint`) on the paper's own networks
//! (`../shared/atla`, the ATLA release), and on garbage.

use controller::checkpoint::{Checkpoint, Value, numpy_f64};
use zo_tests::atla_dir_or_skip;

const ENVS: [(&str, usize, usize); 4] = [("halfcheetah", 17, 6), ("hopper", 11, 3), ("walker", 17, 6), ("ant", 111, 8)];

fn shape(ck: &Checkpoint, model: &Value, name: &str) -> Vec<usize> {
    let sd = ck.state_dict(model).unwrap();
    sd.get(name).unwrap_or_else(|| panic!("{}: no {name}", ck.path.display())).shape.clone()
}

#[test]
fn reads_every_release_checkpoint() {
    let Some(dir) = atla_dir_or_skip("reads_every_release_checkpoint") else { return };
    let mut read = 0;
    for (folder, tag, lstm) in
        [("PPO", "ppo", false), ("ATLA-PPO", "atla-ppo", false), ("ATLA-LSTM-SAPPO", "atla-lstm-sappo", true)]
    {
        for (env, obs, act) in ENVS {
            for (prefix, key, out) in [("model", "policy_model", act), ("attack", "adversary_policy_model", obs)] {
                let path = dir.join(folder).join(format!("{prefix}-{tag}-{env}.model"));
                let ck = Checkpoint::read(&path).unwrap_or_else(|e| panic!("{e}"));
                let model = ck.root.get(key).unwrap_or_else(|| panic!("{}: no {key}", path.display()));
                if lstm {
                    assert_eq!(shape(&ck, &model, "embedding_layer.weight"), vec![64, obs], "{}", path.display());
                    assert_eq!(shape(&ck, &model, "lstm.weight_ih_l0"), vec![256, 64]);
                    assert_eq!(shape(&ck, &model, "output_layer.weight"), vec![out, 64], "{}", path.display());
                } else {
                    assert_eq!(shape(&ck, &model, "affine_layers.0.weight"), vec![64, obs], "{}", path.display());
                    assert_eq!(shape(&ck, &model, "final_mean.weight"), vec![out, 64], "{}", path.display());
                }
                let filter = ck.root.get("envs").and_then(|e| e.index(0)).and_then(|e| e.get("state_filter")).unwrap();
                assert_eq!(filter.class_name().as_deref(), Some("policy_gradients.torch_utils.ZFilter"));
                assert_eq!(filter.get("clip").and_then(|c| c.as_f64()), Some(10.0));
                let rs = filter.get("rs").unwrap();
                assert!(rs.get("_n").and_then(|n| n.as_i64()).unwrap() > 1);
                let mean = numpy_f64(&rs.get("_M").unwrap()).unwrap();
                let s = numpy_f64(&rs.get("_S").unwrap()).unwrap();
                assert_eq!((mean.len(), s.len()), (obs, obs), "{}", path.display());
                assert!(mean.iter().chain(&s).all(|v| v.is_finite()));
                if env == "ant" {
                    // Contrary to shared/atla/README.md, the 84 contact-force inputs were not
                    // zero in training: their running mean is non-zero, so feeding raw zeros
                    // gives z = −mean/std there, not 0.
                    assert!(mean[27..].iter().any(|&v| v != 0.0), "{}", path.display());
                }
                read += 1;
            }
        }
    }
    assert_eq!(read, 24);
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    let dir = std::env::temp_dir().join(format!("zo-ck-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in
        [("empty", &b""[..]), ("text", b"hello"), ("zip", b"PK\x03\x04garbage"), ("pickle", b"\x80\x02\x8a\x0a")]
    {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        let err = Checkpoint::read(&p).unwrap_err().to_string();
        assert!(err.contains(name), "{err}");
    }
    assert!(Checkpoint::read(&dir.join("absent")).unwrap_err().to_string().contains("cannot read"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A flipped byte inside a stored tensor of a zip-format checkpoint fails the entry's
/// CRC-32 (the reader checks every entry), and the error names the entry.
#[test]
fn a_corrupted_zip_entry_fails_its_checksum() {
    let Some(dir) = atla_dir_or_skip("a_corrupted_zip_entry_fails_its_checksum") else { return };
    let path = dir.join("ATLA-LSTM-SAPPO/attack-atla-lstm-sappo-hopper.model");
    let mut bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..2], b"PK", "{} is a zip-format checkpoint", path.display());
    Checkpoint::read(&path).unwrap();
    // The tensors sit in the middle of the archive, well past the pickle and before the
    // central directory.
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    let tmp = std::env::temp_dir().join(format!("zo-ck-crc-{}.model", std::process::id()));
    std::fs::write(&tmp, &bytes).unwrap();
    let err = Checkpoint::read(&tmp).unwrap_err().to_string();
    std::fs::remove_file(&tmp).unwrap();
    assert!(err.to_lowercase().contains("checksum") && err.contains("data/"), "{err}");
}
