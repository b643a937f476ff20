//! The skip rule itself: a missing reference is counted as skipped locally and fails under
//! CI. The probe runs in a child process of this same binary, with its own environment.

use std::process::Command;

use zo_tests::{scratch_dir, skip};

/// Does nothing unless the parent test below starts it with `ZO_SKIP_PROBE` set.
#[test]
fn probe() {
    if std::env::var_os("ZO_SKIP_PROBE").is_some() {
        skip("skips::probe", "the probe's reference is absent");
    }
}

#[test]
fn a_missing_reference_is_counted_locally_and_fails_under_ci() {
    let dir = scratch_dir("skips");
    for (ci, fails) in [("false", false), ("", false), ("true", true), ("1", true)] {
        let log = dir.join(format!("log-{ci}.txt"));
        let out = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "skips::probe", "--test-threads", "1"])
            .env("ZO_SKIP_PROBE", "1")
            .env("ZO_SKIP_LOG", &log)
            .env("CI", ci)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            stdout.contains("1 passed") || stdout.contains("1 failed"),
            "CI={ci:?}: the probe did not run:\n{stdout}"
        );
        assert_eq!(!out.status.success(), fails, "CI={ci:?}:\n{stdout}");
        let logged = std::fs::read_to_string(&log).unwrap_or_default();
        if fails {
            assert!(stdout.contains("under CI every reference must be present"), "CI={ci:?}:\n{stdout}");
            assert_eq!(logged, "", "CI={ci:?}: a failure is not also a skip");
        } else {
            assert_eq!(logged, "skips::probe: the probe's reference is absent\n", "CI={ci:?}");
        }
    }
}
