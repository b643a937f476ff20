//! The default victims compiled into the library (`controller/victims/*.onnx`, trained by
//! `tools/scripts/train_default_victims.sh`), so demos and benchmarks run on a fresh machine with
//! no files to fetch. Command-line tools accept them as `--policy builtin`.

/// The built-in victim bundle's bytes for a gymnasium env id, if one ships.
pub fn builtin(env: &str) -> Option<&'static [u8]> {
    match env {
        "HalfCheetah-v4" => Some(include_bytes!("../victims/halfcheetah.onnx")),
        "Hopper-v4" => Some(include_bytes!("../victims/hopper.onnx")),
        "DubinsRejoin" => Some(include_bytes!("../victims/dubins_rejoin.onnx")),
        _ => None,
    }
}
