//! The README's tutorial ("Attack your own controller") runs as written: `tools/scripts/tutorial.sh`
//! with this build's `zo`, from a spec file and an SB3 zip to an attack, its bit-identical
//! real-time replay with an MCAP, and a jitter report.

use std::process::Command;

use zo_tests::{repo_root, scratch_dir};

use crate::common::{alone, zo_path};

#[test]
fn the_tutorial_runs_as_written() {
    let _alone = alone();
    let out = scratch_dir("tutorial");
    let run = Command::new("bash")
        .arg(repo_root().join("tools/scripts/tutorial.sh"))
        .arg(&out)
        .env("ZO", zo_path())
        .current_dir(repo_root())
        .output()
        .expect("run bash");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "tutorial failed:\n{stdout}\n{stderr}");
    for want in ["SB3 PPO/A2C victim for MyRobot", "schedule written to", "bit-identical: true", "wrote "] {
        assert!(stdout.contains(want), "the tutorial's output lacks {want:?}:\n{stdout}");
    }
    for file in ["my_robot.toml", "ppo.onnx", "attack.json", "attack.mcap", "jitter/STUDY.md", "jitter/jitter.png"] {
        assert!(out.join(file).is_file(), "the tutorial did not write {file}");
    }
}
