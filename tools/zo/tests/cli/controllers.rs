//! `--controller-cmd`: the user's own controller process in the loop, keeping the contract
//! of schedules/IPC.md. The Python example (official iceoryx2 bindings, numpy float64)
//! reproduces the offline total bit for bit; the C example builds with `cc` against the C
//! ABI and completes a Hopper replay; a controller that breaks the contract in any of the
//! ways the plant checks stops the run with exit 1 naming it, and nothing is left running.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use crate::common::{require_process_binaries, typed, zo, zo_path};
use schedules::summary::RunSummary;
use serde_json::Value;
use zo_tests::{reference_python_or_skip, repo_root, scratch_dir};
use zo_tools::reports::{EvalReport, OptimizeReport, ReplayReport};

/// A run's `--json`, as its typed report.
fn run_of(out: &Output) -> RunSummary {
    typed::<ReplayReport>(out).run
}

fn optimize(dir: &Path, env: &str, threat: &str, steps: usize) -> PathBuf {
    let path = dir.join(format!("{env}-{threat}.json"));
    let steps = steps.to_string();
    let args = ["--tau", "10", "--budget", "12", "--steps", &steps, "--seed", "2", "--out", path.to_str().unwrap()];
    let mut all = vec!["optimize", "--env", env, "--policy", "builtin", "--threat", threat, "--json"];
    all.extend(args);
    let _: OptimizeReport = typed(&zo(&all));
    path
}

/// The offline total of `schedule` on the built-in victim, from `zo eval`.
fn offline_total(env: &str, schedule: &Path) -> f64 {
    let attack = format!("schedule:{}", schedule.display());
    typed::<EvalReport>(&zo(&["eval", "--env", env, "--policy", "builtin", "--attack", &attack, "--json"])).mean
}

fn replay_with(schedule: &Path, controller: &str, extra: &[&str]) -> Output {
    let mut args = vec!["replay", "--schedule", schedule.to_str().unwrap(), "--policy", "builtin", "--json"];
    args.extend(["--controller-cmd", controller]);
    args.extend(extra);
    zo(&args)
}

fn python_controller(python: &Path) -> String {
    let script = repo_root().join("examples/controllers/python/zo_controller.py");
    format!("'{}' '{}'", python.display(), script.display())
}

#[test]
fn python_controller_replays_the_builtin_victim_bit_for_bit_with_a_complete_mcap() {
    let test = "python_controller_replays_the_builtin_victim_bit_for_bit_with_a_complete_mcap";
    let Some(python) = reference_python_or_skip(test) else { return };
    let _alone = require_process_binaries();
    let dir = scratch_dir("controller_python");
    // A full episode: HalfCheetah's 1000 steps, in lockstep, recorded.
    let path = optimize(&dir, "HalfCheetah-v4", "obs+time", 1000);
    let offline = offline_total("HalfCheetah-v4", &path);
    let mcap = dir.join("python.mcap");
    let controller = python_controller(&python);
    let run = run_of(&replay_with(&path, &controller, &["--speed", "0", "--mcap", mcap.to_str().unwrap()]));
    let total = run.total_reward;
    assert_eq!(total.to_bits(), offline.to_bits(), "the Python controller: {total} ≠ offline {offline}");
    assert!(run.bit_identical, "{run:?}");
    assert_eq!(run.steps, 1000);
    let check_out = dir.join("python.check.json");
    zo_tests::run_reference(&python, "mcap_check.py", &[&mcap, &check_out]);
    let check: Value = serde_json::from_slice(&std::fs::read(&check_out).unwrap()).unwrap();
    assert_eq!(check["summary"], true, "{check}");
    for topic in ["/adversary/observation", "/controller/action", "/timing"] {
        assert_eq!(check["messages"][topic], 1000, "{topic}: {check}");
    }
    assert_eq!(check["metadata"]["zo.run"]["controller"], controller.as_str(), "{}", check["metadata"]);
    // In real time too (ideal actuation waits for each action: exact at any speed).
    let short = optimize(&dir, "HalfCheetah-v4", "obs", 60);
    let offline = offline_total("HalfCheetah-v4", &short);
    let run = run_of(&replay_with(&short, &controller, &["--speed", "20"]));
    assert_eq!(run.total_reward.to_bits(), offline.to_bits(), "at speed 20: {run:?}");
    // zo live takes the same flag.
    let live = zo(&[
        "live",
        "--env",
        "HalfCheetah-v4",
        "--policy",
        "builtin",
        "--attack",
        "random-jitter",
        "--steps",
        "80",
        "--speed",
        "0",
        "--json",
        "--controller-cmd",
        &controller,
    ]);
    let live = run_of(&live);
    assert!(live.bit_identical, "zo live with the Python controller: {live:?}");
}

#[test]
fn the_python_controller_refuses_another_contract_version() {
    let Some(python) = reference_python_or_skip("the_python_controller_refuses_another_contract_version") else {
        return;
    };
    let out = Command::new(&python)
        .arg(repo_root().join("examples/controllers/python/zo_controller.py"))
        .arg("--policy")
        .arg(repo_root().join("controller/victims/halfcheetah.onnx"))
        .envs(contract_env("2"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("zo speaks contract version 2; this controller speaks version 1"), "{err}");
}

/// The environment zo gives a controller, with contract version `version`, for a session
/// nobody runs.
fn contract_env(version: &str) -> Vec<(&'static str, String)> {
    use schedules::contract as c;
    vec![
        (c::ENV_SESSION, format!("nobody-{}", std::process::id())),
        (c::ENV_CONTRACT_VERSION, version.to_string()),
        (c::ENV_OBS_WIDTH, "11".into()),
        (c::ENV_ACT_WIDTH, "3".into()),
        (c::ENV_WAIT, "poll".into()),
        (c::ENV_POLL_WINDOW_US, "200".into()),
        (c::ENV_TIMEOUT_S, "1".into()),
    ]
}

#[test]
fn c_controller_builds_and_completes_a_short_hopper_replay() {
    let _alone = require_process_binaries();
    let bin_dir = zo_path().parent().unwrap().to_path_buf();
    let lib = ["libzo_controller.so", "deps/libzo_controller.so"].iter().map(|p| bin_dir.join(p)).find(|p| p.is_file());
    let lib =
        lib.unwrap_or_else(|| panic!("libzo_controller.so is not under {}: build the workspace", bin_dir.display()));
    let dir = scratch_dir("controller_c");
    let out = Command::new("bash")
        .arg(repo_root().join("examples/controllers/c/build.sh"))
        .arg(lib.parent().unwrap())
        .output()
        .unwrap();
    assert!(out.status.success(), "build.sh: {}", String::from_utf8_lossy(&out.stderr));
    let exe = lib.with_file_name("linear_hopper");
    let path = optimize(&dir, "Hopper-v4", "time", 40);
    for speed in ["0", "5"] {
        let run = run_of(&replay_with(&path, exe.to_str().unwrap(), &["--speed", speed]));
        assert!((1..=40).contains(&run.steps), "{run:?}");
        assert!(run.total_reward.is_finite(), "{run:?}");
        assert!(run.busy_fraction.controller.is_some(), "the C controller's CPU is reported: {run:?}");
    }
    // The header's zo_observation is the library's, and its constants are the contract's.
    let probe = dir.join("layout.c");
    std::fs::write(
        &probe,
        "#include <stdio.h>\n#include <stddef.h>\n#include \"zo_controller.h\"\n\
         int main(void) { printf(\"%zu %zu %zu %zu %zu %zu %zu %zu %d %d %d %d %d\", sizeof(zo_observation), \
         offsetof(zo_observation, seq), offsetof(zo_observation, z), offsetof(zo_observation, z_len), \
         offsetof(zo_observation, release_ns), offsetof(zo_observation, next_due_ns), \
         offsetof(zo_observation, arrived_ns), _Alignof(zo_observation), ZO_CONTRACT_VERSION, ZO_OK, ZO_STOP, \
         ZO_TIMEOUT, ZO_ERROR); return 0; }\n",
    )
    .unwrap();
    let probe_exe = dir.join("layout");
    let include = repo_root().join("controller/c_abi/include");
    let cc = Command::new("cc")
        .args(["-std=c11", "-Wall", "-Werror", "-I", include.to_str().unwrap(), probe.to_str().unwrap(), "-o"])
        .arg(&probe_exe)
        .output()
        .unwrap();
    assert!(cc.status.success(), "cc: {}", String::from_utf8_lossy(&cc.stderr));
    let printed = String::from_utf8(Command::new(&probe_exe).output().unwrap().stdout).unwrap();
    use zo_controller::ZoObservation as O;
    let rust = format!(
        "{} {} {} {} {} {} {} {} {} {} {} {} {}",
        size_of::<O>(),
        std::mem::offset_of!(O, seq),
        std::mem::offset_of!(O, z),
        std::mem::offset_of!(O, z_len),
        std::mem::offset_of!(O, release_ns),
        std::mem::offset_of!(O, next_due_ns),
        std::mem::offset_of!(O, arrived_ns),
        align_of::<O>(),
        schedules::contract::CONTRACT_VERSION,
        zo_controller::ZO_OK,
        zo_controller::ZO_STOP,
        zo_controller::ZO_TIMEOUT,
        zo_controller::ZO_ERROR
    );
    assert_eq!(printed, rust, "zo_controller.h against the library");
    // The library refuses another contract version on its own, naming both.
    let out = Command::new(&exe).envs(contract_env("2")).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("zo speaks contract version 2; this controller library speaks version 1"), "{err}");
}

/// Processes still alive (not zombies) whose command line or pid names this run.
fn survivors(session_prefix: &str, pid: Option<u32>) -> Vec<String> {
    let mut left = vec![];
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(p) = entry.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
        let stat = std::fs::read_to_string(entry.path().join("stat")).unwrap_or_default();
        let zombie = stat.rsplit_once(") ").is_some_and(|(_, rest)| rest.starts_with('Z') || rest.starts_with('X'));
        if stat.is_empty() || zombie {
            continue;
        }
        let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(session_prefix) || Some(p) == pid {
            left.push(format!("{p}: {cmdline}"));
        }
    }
    left
}

#[test]
fn a_controller_that_breaks_the_contract_stops_the_run_naming_it() {
    let Some(python) = reference_python_or_skip("a_controller_that_breaks_the_contract_stops_the_run_naming_it") else {
        return;
    };
    let _alone = require_process_binaries();
    let dir = scratch_dir("controller_misbehaving");
    let path = optimize(&dir, "HalfCheetah-v4", "obs", 30);
    // Faithful actuation holds the last action through misses: a hang shows only as silence
    // past the limit, so that run must outlast it (200 steps at speed 1: 10 s).
    let long = optimize(&dir, "HalfCheetah-v4", "obs", 200);
    let script = repo_root().join("tools/zo/tests/cli/controllers/misbehaving.py");
    for (mode, expected) in [
        ("exit0", "exited before the run's end (exit status: 0)"),
        ("exit3", "exited early (exit status: 3)"),
        ("width", "broke the contract: action 5: act_len = 7, the plant's actions are 6 wide"),
        ("nan", "broke the contract: action 5: action[5] = NaN"),
        ("stale", "broke the contract: action 4 after action 4: a stale sequence number"),
        ("version", "broke the contract: speaks contract version 99; this zo speaks version 1"),
        ("hello", "broke the contract: hello: obs_width = 18, the plant's are 17 wide"),
        ("hang", "for 5.0 s: it hangs, or has stopped"),
    ] {
        let pidfile = dir.join(format!("{mode}.pid"));
        let cmd = format!("'{}' '{}' '{}' {mode} 5", python.display(), script.display(), pidfile.display());
        for actuation in ["ideal", "faithful"] {
            if mode != "hang" && actuation == "faithful" {
                continue;
            }
            // Faithful actuation is a real-time mode (lockstep is always ideal).
            let (schedule, speed) = if actuation == "faithful" { (&long, "1") } else { (&path, "0") };
            let mut child = Command::new(zo_path())
                .args(["replay", "--schedule", schedule.to_str().unwrap(), "--policy", "builtin", "--speed", speed])
                .args(["--actuation", actuation, "--controller-cmd", &cmd])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            let session = format!("--session {}-", child.id());
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            let status = child.wait().unwrap();
            let ended = Instant::now();
            assert_eq!(status.code(), Some(1), "{mode}, {actuation}: {err}");
            let last = err.lines().last().unwrap_or_default();
            assert!(last.starts_with("zo: error: "), "{mode}: {err}");
            assert!(last.contains(&format!("the controller `{cmd}`")), "{mode}: the controller is not named: {last}");
            assert!(last.contains(expected), "{mode}: expected «{expected}» in: {last}");
            let pid = std::fs::read_to_string(&pidfile).ok().and_then(|p| p.trim().parse().ok());
            loop {
                let left = survivors(&session, pid);
                if left.is_empty() {
                    break;
                }
                assert!(ended.elapsed() < Duration::from_secs(1), "{mode}: still running 1 s after zo: {left:?}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
}

/// A controller that does not answer its first observations (start-up, a slow import) is
/// not charged for its start-up: its busy share counts from its first action, so it stays a
/// fraction of a CPU (it read 1.1–11.7 "of a CPU" when the baseline was taken at state 2).
#[test]
fn a_controller_that_skips_its_first_answers_gets_a_true_busy_share() {
    let Some(python) = reference_python_or_skip("a_controller_that_skips_its_first_answers_gets_a_true_busy_share")
    else {
        return;
    };
    let _alone = require_process_binaries();
    let dir = scratch_dir("controller_skips");
    let path = optimize(&dir, "HalfCheetah-v4", "obs", 40);
    let script = repo_root().join("tools/zo/tests/cli/controllers/misbehaving.py");
    let pidfile = dir.join("skip.pid");
    let cmd = format!("'{}' '{}' '{}' skip 3", python.display(), script.display(), pidfile.display());
    let out = zo(&[
        "replay",
        "--schedule",
        path.to_str().unwrap(),
        "--policy",
        "builtin",
        "--speed",
        "1",
        "--actuation",
        "faithful",
        "--controller-cmd",
        &cmd,
        "--json",
    ]);
    let run = run_of(&out);
    assert!(run.deadline_misses >= 3, "the skipped answers are misses: {run:?}");
    let busy = run.busy_fraction.controller.unwrap();
    assert!(busy > 0.0 && busy < 1.0, "controller busy share {busy}: {run:?}");
}

#[test]
fn controller_cmd_is_checked_before_anything_starts() {
    let dir = scratch_dir("controller_flags");
    let path = optimize(&dir, "HalfCheetah-v4", "obs", 10);
    for (extra, expected) in [
        (vec!["--controller-cmd", "  "], "--controller-cmd: an empty command line"),
        (vec!["--controller-cmd", "true", "--engine", "tract"], "--engine chooses the built-in controller's engine"),
    ] {
        let mut args = vec!["replay", "--schedule", path.to_str().unwrap(), "--policy", "builtin"];
        args.extend(&extra);
        let out = zo(&args);
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(expected), "{}", String::from_utf8_lossy(&out.stderr));
    }
}

/// The Python example's ctypes structures against the Rust payloads, field by field
/// (iceoryx2 itself checks only their size, alignment and type name).
#[test]
fn the_python_structures_are_the_rust_payloads() {
    let Some(python) = reference_python_or_skip("the_python_structures_are_the_rust_payloads") else { return };
    let script = "import ctypes, json, sys\n\
        sys.path.insert(0, sys.argv[1])\n\
        import zo_contract as c\n\
        out = {}\n\
        for t in (c.ControllerHello, c.Observation, c.Action):\n\
        \x20   out[t.type_name()] = [ctypes.sizeof(t), ctypes.alignment(t), [[f, getattr(t, f).offset, getattr(t, f).size] for f, _ in t._fields_]]\n\
        print(json.dumps(out))\n";
    let dir = repo_root().join("examples/controllers/python");
    let out = Command::new(&python).args(["-c", script, dir.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let py: Value = serde_json::from_slice(&out.stdout).unwrap();
    macro_rules! layout {
        ($t:ty, $($field:ident),+) => {{
            // SAFETY: all-zero bytes are a valid value of these integer/float structs.
            let v: $t = unsafe { std::mem::zeroed() };
            serde_json::json!([
                std::mem::size_of::<$t>(),
                std::mem::align_of::<$t>(),
                [$([stringify!($field), std::mem::offset_of!($t, $field), std::mem::size_of_val(&v.$field)]),+]
            ])
        }};
    }
    use schedules::contract::ControllerHello;
    use schedules::ipc::{Action, Observation};
    let rust = serde_json::json!({
        "zo::ControllerHello": layout!(ControllerHello, contract_version, obs_width, act_width, pid, name),
        "zo::Observation": layout!(Observation, seq, stop, z_len, z, delta, release_ns, next_due_ns),
        "zo::Action": layout!(Action, seq, act_len, action, release_ns, sent_ns, observation_hop_ns, cpu_ns),
    });
    assert_eq!(py, rust, "the Python structures differ from the Rust payloads");
}

/// A controller slower than the period, in faithful actuation: its late answers are dropped,
/// the previous action held, every instant a deadline miss — and the run ends on time (the
/// client answers the newest observation waiting, so no queue builds up).
#[test]
fn a_controller_slower_than_the_period_misses_deadlines_and_does_not_hang() {
    let Some(python) =
        reference_python_or_skip("a_controller_slower_than_the_period_misses_deadlines_and_does_not_hang")
    else {
        return;
    };
    let _alone = require_process_binaries();
    let slow = format!("{} --work-us 2000", python_controller(&python));
    let started = Instant::now();
    let out = zo(&[
        "live",
        "--env",
        "HalfCheetah-v4",
        "--policy",
        "builtin",
        "--attack",
        "none",
        "--actuation",
        "faithful",
        "--speed",
        "50",
        "--steps",
        "500",
        "--json",
        "--controller-cmd",
        &slow,
    ]);
    let run = run_of(&out);
    let wall = started.elapsed();
    assert_eq!(run.steps, 500, "{run:?}");
    let misses = run.deadline_misses;
    assert!(misses >= 400, "2 ms of work at 1 kHz: {misses} misses of 500: {run:?}");
    assert_eq!(run.unreachable_instants, 0, "no timing attack ran: {run:?}");
    let compute = run.controller_compute_us.unwrap().p50;
    assert!(compute >= 2000.0, "the controller's compute is reported: {compute} µs");
    // 500 instants of 1 ms: the run takes its half second, not the controller's queue.
    assert!(wall < Duration::from_secs(30), "the run took {wall:?}");
}
