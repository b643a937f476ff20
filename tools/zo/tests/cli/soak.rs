//! The soak of the real-time loop, short: `tools/bench/soak.py` runs the three processes for 20 s
//! at 1 kHz with an MCAP and checks, with the official MCAP reader, that no message was lost
//! or repeated on any stream; here also that no process's memory grew by more than a few
//! MB. The documented 10-minute run is the same script (README).

use std::process::Command;

use serde_json::Value;
use zo_tests::{reference_python_or_skip, repo_root, scratch_dir};

use crate::common::{alone, zo_path};

#[test]
fn twenty_seconds_at_1_khz_lose_and_repeat_nothing() {
    let _alone = alone();
    let Some(python) = reference_python_or_skip("soak") else { return };
    let dir = scratch_dir("soak");
    let out = Command::new(python)
        .arg(repo_root().join("tools/bench/soak.py"))
        .args(["--seconds", "20", "--out", dir.to_str().unwrap(), "--zo", zo_path().to_str().unwrap()])
        .output()
        .expect("run tools/bench/soak.py");
    let report: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("soak.py printed no report ({e}): {}", String::from_utf8_lossy(&out.stderr)));
    assert!(out.status.success(), "soak failures: {}", report["failures"]);
    assert_eq!(report["live"]["steps"], 20_000);
    for topic in ["/plant/state", "/adversary/request", "/adversary/observation", "/controller/action", "/timing"] {
        let t = &report["mcap"]["topics"][topic];
        assert_eq!(t["seq_gaps"], 0, "{topic}");
        assert_eq!(t["seq_repeats"], 0, "{topic}");
    }
    for p in ["zo", "plant_sim", "controller", "adversary"] {
        let growth = report["rss_kib"][p]["growth"].as_i64().unwrap();
        assert!(growth < 8 * 1024, "{p} grew by {growth} KiB in 20 s");
    }
    let _ = std::fs::remove_file(dir.join("soak.mcap"));
}
