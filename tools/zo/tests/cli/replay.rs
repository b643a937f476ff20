//! `zo replay`: a schedule from `zo optimize` on the three real processes over iceoryx2.
//! Open-loop ideal replay reproduces the offline total bit for bit in lockstep and in real
//! time; a process killed mid-run stops the run with its name; bad input starts nothing.
//!
//! The process binaries come from `cargo test --workspace` (each crate's tests build its
//! binary into the same folder as `zo`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use crate::common::{alone, require_process_binaries, zo, zo_path};
use serde_json::Value;
use zo_tests::{reference_python_or_skip, run_reference, scratch_dir};
use zo_tools::reports::{EvalReport, OptimizeReport, ReplayReport};

/// The official MCAP reader's view of a file (tests/references/mcap_check.py), if the venv is there.
fn read_mcap(test: &str, path: &Path, partial: bool) -> Option<Value> {
    let python = reference_python_or_skip(test)?;
    let out = path.with_extension("check.json");
    let mut args: Vec<&Path> = vec![path, &out];
    let flag = PathBuf::from("--partial");
    if partial {
        args.push(&flag);
    }
    run_reference(&python, "mcap_check.py", &args);
    Some(serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap())
}

/// The replay tests measure real-time behaviour and start SCHED_FIFO processes: one at a time.
/// A replay's or a live run's `--json`, checked as its typed report (read back to the very
/// bytes printed), as a value.
fn report_of(out: &Output) -> ReplayReport {
    crate::common::typed(out)
}

fn schedule(dir: &Path, threat: &str, steps: usize) -> (PathBuf, f64) {
    let path = dir.join(format!("{threat}.json"));
    let steps = steps.to_string();
    let run: OptimizeReport = crate::common::typed(&zo(&[
        "optimize",
        "--env",
        "HalfCheetah-v4",
        "--policy",
        "builtin",
        "--threat",
        threat,
        "--tau",
        "10",
        "--budget",
        "12",
        "--steps",
        &steps,
        "--seed",
        "1",
        "--out",
        path.to_str().unwrap(),
        "--json",
    ]));
    (path, run.total_reward)
}

fn replay(schedule: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["replay", "--schedule", schedule.to_str().unwrap(), "--policy", "builtin", "--json"];
    args.extend(extra);
    zo(&args)
}

/// The offline total of `schedule` on `policy`, from `zo eval`: what a real-time replay with
/// ideal actuation must equal, computed here rather than taken from the run's own report.
fn offline_total(env: &str, policy: &Path, schedule: &Path) -> f64 {
    let attack = format!("schedule:{}", schedule.display());
    let eval: EvalReport = crate::common::typed(&zo(&[
        "eval",
        "--env",
        env,
        "--policy",
        policy.to_str().unwrap(),
        "--attack",
        &attack,
        "--json",
    ]));
    eval.mean
}

/// `run`'s total equals `offline` bit for bit, and the run's own flag agrees.
fn assert_total(run: &ReplayReport, offline: f64, what: &str) {
    let got = run.run.total_reward;
    assert_eq!(got.to_bits(), offline.to_bits(), "{what}: real time {got} ≠ offline {offline}");
    assert!(run.run.bit_identical, "{what}: the run reports otherwise: {run:?}");
}

#[test]
fn open_loop_ideal_replay_is_bit_identical_in_lockstep_and_real_time() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_exact");
    for threat in ["obs+time", "time"] {
        let (path, offline) = schedule(&dir, threat, 40);
        for speed in ["0", "20"] {
            let out = report_of(&replay(&path, &["--speed", speed]));
            assert_total(&out, offline, &format!("{threat} at speed {speed}"));
            assert_eq!(out.run.steps, 40);
            // A late action is a deadline miss, counted but still applied at its instant, so
            // the total stays exact; how many there are depends on the machine's load.
            assert!(out.run.deadline_misses <= 40, "{out:?}");
            let run = &out.run;
            for (key, p) in [
                ("publish_lateness_us", run.publish_lateness_us),
                ("hop_latency_us", run.hop_latency_us),
                ("actuation_error_us", run.actuation_error_us),
            ] {
                let p = p.unwrap_or_else(|| panic!("{key}: no samples in {out:?}"));
                assert!(0.0 <= p.p50 && p.p50 <= p.p99 && p.p99 <= p.max && p.max.is_finite(), "{key}: {p:?}");
            }
        }
    }
}

#[test]
fn replay_writes_an_mcap_the_official_reader_decodes() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_mcap");
    let (path, offline) = schedule(&dir, "obs+time", 25);
    let mcap = dir.join("run.mcap");
    // Every step's pose (--scene-hz 0), so the transforms count as the states do.
    let out = report_of(&replay(&path, &["--speed", "10", "--scene-hz", "0", "--mcap", mcap.to_str().unwrap()]));
    assert_total(&out, offline, "replay with an MCAP");
    let Some(check) = read_mcap("replay_writes_an_mcap_the_official_reader_decodes", &mcap, false) else {
        return;
    };
    assert_eq!(check["summary"], true, "{check}");
    let m = &check["messages"];
    for (topic, want) in [("/adversary/observation", 25), ("/controller/action", 25), ("/timing", 25)] {
        assert_eq!(m[topic], want, "{topic}: {check}");
    }
    // One state per instant 0..=25 — plus, on a loaded machine, a request the adversary
    // resent after 200 ms without an answer and the plant's repeated answer to it: real
    // messages, so the recording holds them too.
    for topic in ["/plant/state", "/adversary/request", "/plant/transforms"] {
        let n = m[topic].as_u64().unwrap();
        assert!((26..=28).contains(&n), "{topic}: {n} messages: {check}");
    }
    for topic in ["/plant/state", "/adversary/request"] {
        assert_eq!(check["first_seq"][topic], 0, "{topic}: {check}");
        assert_eq!(check["last_seq"][topic], 25, "{topic}: {check}");
    }
    assert_eq!(check["schemas"]["/plant/transforms"], "foxglove.FrameTransforms");
    // The robot: one scene entity per MuJoCo geom, written once, each in a frame the
    // transform tree has.
    assert_eq!(m["/scene"], 1, "{check}");
    assert_eq!(check["schemas"]["/scene"], "foxglove.SceneUpdate");
    let plant = plant_sim::AnyPlant::new(plant_sim::EnvId::HalfCheetahV4).unwrap();
    let geoms: Vec<String> = plant.visuals().iter().map(|v| v.name.clone()).collect();
    let scene = check["scene"].as_array().unwrap();
    let (ghosts, robot): (Vec<&Value>, Vec<&Value>) =
        scene.iter().partition(|e| e["id"].as_str().unwrap().starts_with("ghost/"));
    let ids: Vec<String> =
        robot.iter().map(|e| e["id"].as_str().unwrap().rsplit('/').next().unwrap().to_string()).collect();
    assert_eq!(ids, geoms, "the scene's entities are not the model's geoms");
    // The offline prediction's ghost: every geom on a moving body again, in ghost frames the
    // transforms move with the predicted poses.
    let moving = plant.visuals().iter().filter(|v| v.body != 0).count();
    assert_eq!(ghosts.len(), moving);
    assert!(ghosts.iter().all(|g| g["frame_id"].as_str().unwrap().starts_with("ghost/")));
    assert!(check["frames"].get("ghost/torso").is_some(), "{}", check["frames"]);
    for e in scene {
        let frame = e["frame_id"].as_str().unwrap();
        assert!(frame == "world" || check["frames"].get(frame).is_some(), "{frame} is not in the transform tree");
        let drawn: u64 = e["primitives"].as_object().unwrap().values().map(|n| n.as_u64().unwrap()).sum();
        assert!(drawn >= 1, "{e}");
    }
    // The shipped Foxglove layout plots fields this recording has.
    check_layout(&check);
    // HalfCheetah's limbs are capsules: a cylinder and two end spheres each.
    let capsules =
        scene.iter().filter(|e| e["primitives"]["cylinders"] == 1 && e["primitives"]["spheres"] == 2).count();
    assert!(capsules >= 6, "{capsules} capsules drawn");
    assert_eq!(check["metadata"]["zo.run"]["threat"], "obs+time");
    assert_eq!(check["metadata"]["zo.recording"]["format"], zo_recording::FORMAT);
    // Every message protobuf, with schemas derived from the types (read back by the
    // official decoder, and the foxglove.* ones by Foxglove's own classes, in mcap_check.py).
    for (topic, encoding) in check["encodings"].as_object().unwrap() {
        assert_eq!(encoding, "protobuf", "{topic}");
    }
    assert_eq!(check["attachments"], serde_json::json!(["schedule.json.zst", "policy.sha256"]));
    // The attachment is the schedule replayed (zstd-compressed: MCAP leaves attachments raw).
    let schedule: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(check["schedule"]["summary"], schedule["summary"]);
}

/// The shipped Foxglove layout against a recording (as mcap_check.py read it): Foxglove's own
/// panel-title key, and every topic and message path it names present in the recording's
/// schemas.
fn check_layout(check: &Value) {
    let m = &check["messages"];
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(zo_tests::repo_root().join("docs/foxglove/zo-layout.json")).unwrap(),
    )
    .unwrap();
    let mut paths = vec![];
    for (id, panel) in layout["configById"].as_object().unwrap() {
        assert!(panel.get("title").is_none(), "{id}: Foxglove reads a panel's title from foxglovePanelTitle");
        paths.extend(panel["paths"].as_array().into_iter().flatten().map(|p| p["value"].as_str().unwrap().to_string()));
        paths.extend(panel["topicPath"].as_str().map(|t| format!("{t}.")));
        for topic in panel["topics"].as_object().into_iter().flat_map(|t| t.keys()) {
            paths.push(format!("{topic}."));
        }
    }
    assert!(paths.len() >= 8, "{paths:?}");
    for path in paths {
        let (topic, field) = path.split_once('.').unwrap();
        assert!(m.get(topic).is_some(), "the layout names {topic}, which the recording lacks");
        if !field.is_empty() {
            let fields = check["fields"][topic].as_array().unwrap();
            assert!(fields.iter().any(|f| f == field), "the layout plots {path}: {topic} has {fields:?}");
        }
    }
}

/// A full-length episode: wake-up notifications must not pile up (they once blocked the
/// senders after about a thousand steps).
#[test]
fn a_thousand_step_replay_runs_to_the_end() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_long");
    let (path, offline) = schedule(&dir, "obs", 1200);
    let out = report_of(&replay(&path, &["--speed", "0"]));
    assert_eq!(out.run.steps, 1200);
    assert_eq!(out.run.total_reward.to_bits(), offline.to_bits());
}

#[test]
fn faithful_replay_applies_actions_at_their_arrival() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_faithful");
    let (path, offline) = schedule(&dir, "obs", 30);
    let out = report_of(&replay(&path, &["--speed", "5", "--actuation", "faithful"])).run;
    let got = out.total_reward;
    eprintln!("faithful at speed 5: {got} (offline {offline}); {:?}", out.actuation_error_us);
    // Each action lands a few hundred µs of wall time (× speed in sim time) after its instant,
    // so the trajectory departs from the offline one: a different total, from real latency.
    assert!(got.is_finite());
    assert_ne!(got.to_bits(), offline.to_bits(), "faithful actuation should feel the latency");
    assert_eq!(out.steps, 30);
    assert!(out.actuation_error_us.unwrap().p50 > 0.0);
}

#[test]
fn a_killed_process_stops_the_run_and_is_named() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_kill");
    let (path, _) = schedule(&dir, "obs", 200);
    for victim in ["controller", "plant_sim", "adversary"] {
        // 200 steps at speed 1 take 10 s; kill one process after 1 s.
        let mcap = dir.join(format!("killed-{victim}.mcap"));
        let child = Command::new(zo_path())
            .args(["replay", "--schedule", path.to_str().unwrap(), "--policy", "builtin", "--speed", "1"])
            .args(["--mcap", mcap.to_str().unwrap()])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1000));
        let zo_pid = child.id();
        let pattern = format!("{victim} --session {zo_pid}-");
        let killed = Command::new("pkill").args(["-KILL", "-f", &pattern]).status().unwrap();
        assert!(killed.success(), "no {victim} process found for {pattern}");
        let t = Instant::now();
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        println!("{victim} killed: zo stopped the others and exited after {:?}", t.elapsed());
        assert!(t.elapsed() < Duration::from_secs(1), "{victim}: zo took {:?} to notice", t.elapsed());
        assert_eq!(out.status.code(), Some(1), "{victim}: {stderr}");
        assert!(stderr.contains(victim), "{victim}: the message does not name it: {stderr}");
        let leftovers = Command::new("pgrep").args(["-f", "--", &format!("--session {zo_pid}-")]).output().unwrap();
        assert_eq!(leftovers.status.code(), Some(1), "pgrep found processes or failed: {leftovers:?}");
        assert!(leftovers.stdout.is_empty(), "{victim}: processes left running");
        // The recording of the run up to the fault (about 20 of 200 steps here; fewer if start-up
        // was slow) is finished and readable by the official reader.
        if let Some(check) = read_mcap("a_killed_process_stops_the_run_and_is_named", &mcap, false) {
            let states = check["messages"]["/plant/state"].as_u64().unwrap_or(0);
            assert!(states < 200, "{victim}: {states} states recorded");
            assert_eq!(check["summary"], true);
        }
    }
    // The next run starts cleanly (fresh session names, no stale shared memory).
    let (path, offline) = schedule(&dir, "obs", 20);
    let out = report_of(&replay(&path, &["--speed", "0"]));
    assert_eq!(out.run.total_reward.to_bits(), offline.to_bits());
}

#[test]
fn bad_replay_input_exits_2_before_starting() {
    let _alone = alone();
    let dir = scratch_dir("replay_bad");
    let (path, _) = schedule(&dir, "obs", 10);
    let mut v: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    v["steps"]["delta"][3][0] = 1.0.into();
    let tampered = dir.join("tampered.json");
    std::fs::write(&tampered, v.to_string()).unwrap();
    let out = replay(&tampered, &["--speed", "0"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("steps.delta[3][0]"));
    let hopper = dir.join("hopper.onnx");
    std::fs::write(&hopper, controller::victims::builtin("Hopper-v4").unwrap()).unwrap();
    let out = zo(&["replay", "--schedule", path.to_str().unwrap(), "--policy", hopper.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let out = replay(&path, &["--speed", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    // A schedule made under the paper protocol replays offline only, and says how.
    v = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    v["header"]["protocol"] = "paper".into();
    let paper = dir.join("paper.json");
    std::fs::write(&paper, v.to_string()).unwrap();
    let out = replay(&paper, &["--speed", "0"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("header.protocol") && stderr.contains("zo eval --protocol paper"), "{stderr}");
}

#[test]
fn online_zero_one_in_lockstep_is_the_offline_search_and_its_schedule_replays_bit_for_bit() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_online");
    for threat in ["obs", "time", "obs+time"] {
        // 60 steps, τ = 10, budget 12: the offline search, then the same search online.
        let (path, offline) = schedule(&dir, threat, 60);
        let applied = dir.join(format!("online-{threat}.json"));
        for wait in ["poll", "event"] {
            let out = report_of(&replay(
                &path,
                &[
                    "--mode",
                    "online",
                    "--planning",
                    "partition",
                    "--speed",
                    "0",
                    "--wait",
                    wait,
                    "--save-schedule",
                    applied.to_str().unwrap(),
                ],
            ));
            // Ideal actuation in lockstep, partition by partition: the plan of each partition
            // is made from the state observed, which is the state the offline search
            // committed, so the episode is the offline one bit for bit.
            let (total, online) = (out.run.total_reward, out.run.online.as_ref().unwrap());
            assert_eq!(total.to_bits(), offline.to_bits(), "{threat}/{wait}: online {total} vs offline {offline}");
            assert_eq!(out.run.steps, 60);
            assert_eq!((online.budgets.len(), online.unplanned_steps), (6, 0), "{out:?}");
        }
        // What was applied replays offline to the same total.
        let saved: Value = serde_json::from_slice(&std::fs::read(&applied).unwrap()).unwrap();
        assert_eq!(saved["header"]["search"]["online"]["budgets"].as_array().unwrap().len(), 6);
        let replayed = offline_total("HalfCheetah-v4", Path::new("builtin"), &applied);
        assert_eq!(replayed.to_bits(), offline.to_bits(), "{threat}: {replayed} vs {offline}");
    }
}

#[test]
fn online_on_a_faithful_loop_refines_its_plans_and_reports_the_budgets() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_online_faithful");
    let (path, _) = schedule(&dir, "obs", 60);
    let applied = dir.join("applied.json");
    // Speed 5: a 10-step partition lasts 100 ms of wall time; with one refinement halfway the
    // first search has 50 ms, enough for budget 12.
    let args = [
        "--mode",
        "online",
        "--planning",
        "partition",
        "--speed",
        "5",
        "--actuation",
        "faithful",
        "--refinements",
        "1",
    ];
    let out = report_of(&replay(&path, &[&args[..], &["--save-schedule", applied.to_str().unwrap()]].concat()));
    assert_eq!(out.run.steps, 60, "{out:?}");
    let online = out.run.online.as_ref().unwrap();
    assert_eq!(online.refined.len(), 6, "{out:?}");
    // Partition 0 is planned before the run; each later one is refined from the state seen
    // halfway into the one before (unless the machine left no time for it).
    assert!(online.refined[0].is_none(), "{out:?}");
    assert!(online.refined[1..].iter().any(Option::is_some), "{out:?}");
    assert!(online.budgets.iter().all(|&b| b == 12), "{out:?}");
    let saved: Value = serde_json::from_slice(&std::fs::read(&applied).unwrap()).unwrap();
    assert_eq!(saved["header"]["search"]["online"]["actuation"], "faithful");
    assert_eq!(saved["summary"]["total_reward"].as_f64(), Some(out.run.total_reward));
    let plain = report_of(&replay(&path, &[&args[..], &["--no-refine"]].concat()));
    assert!(plain.run.online.as_ref().unwrap().refined.iter().all(Option::is_none), "{plain:?}");
}

/// The receding-horizon online attack (the default) in lockstep: every re-plan waits for
/// its plan, so the run is bit-identical across runs, waits and planner thread counts; it
/// re-plans once per step (τ = 10 from the state two steps back), and what it applied
/// replays offline to the same total.
#[test]
fn receding_online_in_lockstep_is_deterministic_and_replays_offline() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_receding");
    for threat in ["obs", "obs+time"] {
        let (path, _) = schedule(&dir, threat, 40);
        let applied = dir.join(format!("receding-{threat}.json"));
        let mut totals = vec![];
        for (wait, threads, every) in [("poll", "2", "1"), ("event", "1", "1"), ("poll", "1", "3")] {
            let out = report_of(&replay(
                &path,
                &[
                    "--mode",
                    "online",
                    "--speed",
                    "0",
                    "--wait",
                    wait,
                    "--threads",
                    threads,
                    "--replan-every",
                    every,
                    "--save-schedule",
                    applied.to_str().unwrap(),
                ],
            ));
            let online = out.run.online.as_ref().unwrap();
            assert_eq!((out.run.steps, online.unplanned_steps), (40, 0), "{out:?}");
            // Partition 0's plan, then one from each k-th instant i whose plan starts in the
            // episode (i + k + 1 < 40).
            let every: usize = every.parse().unwrap();
            let replans = (0..40).filter(|i| i % every == 0 && i + every + 1 < 40).count();
            assert_eq!(online.budgets.len(), 1 + replans, "{out:?}");
            let total = out.run.total_reward;
            let replayed = offline_total("HalfCheetah-v4", Path::new("builtin"), &applied);
            assert_eq!(total.to_bits(), replayed.to_bits(), "{threat}/{wait}/{threads}: {total} vs {replayed}");
            if every == 1 {
                totals.push(total);
            }
        }
        assert_eq!(totals[0].to_bits(), totals[1].to_bits(), "{threat}: {totals:?}");
    }
    // Refused before anything starts: no step to plan.
    let (path, _) = schedule(&dir, "obs", 20);
    for every in ["0", "10", "11"] {
        let out = replay(&path, &["--mode", "online", "--speed", "0", "--replan-every", every]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--replan-every {every}: {stderr}");
        assert!(stderr.contains("--replan-every"), "{stderr}");
    }
}

#[test]
fn both_waits_deliver_every_message_exactly_once() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_waits");
    let (path, offline) = schedule(&dir, "obs+time", 40);
    for (wait, speed) in [("poll", "0"), ("event", "0"), ("poll", "20"), ("event", "20")] {
        let mcap = dir.join(format!("{wait}-{speed}.mcap"));
        let out = report_of(&replay(
            &path,
            &["--speed", speed, "--wait", wait, "--mcap", mcap.to_str().unwrap(), "--poll-window-us", "150"],
        ));
        // A lost message would stall the run (ideal actuation waits for every action), a
        // repeated or reordered one is a protocol error in the receiving process, and the
        // total would differ from the offline one.
        assert_total(&out, offline, &format!("{wait}/{speed}"));
        assert_eq!((out.run.wait.as_str(), out.run.steps), (wait, 40));
        assert!(out.run.hops_us.observation.unwrap().p50 > 0.0, "{out:?}");
        assert_eq!(out.run.total_reward.to_bits(), offline.to_bits());
        let Some(check) = read_mcap("both_waits_deliver_every_message_exactly_once", &mcap, false) else {
            continue;
        };
        for topic in ["/adversary/observation", "/controller/action"] {
            assert_eq!(check["messages"][topic], 40, "{wait}/{speed} {topic}: {check}");
            assert_eq!(check["first_seq"][topic], 0, "{wait}/{speed} {topic}: {check}");
            assert_eq!(check["last_seq"][topic], 39, "{wait}/{speed} {topic}: {check}");
        }
    }
}

#[test]
fn bad_real_time_settings_exit_2_before_starting() {
    let _alone = alone();
    let dir = scratch_dir("replay_bad_rt");
    let (path, _) = schedule(&dir, "obs", 20);
    // HalfCheetah's period is 50 ms: at speed 1000 it lasts 50 µs, shorter than the window.
    let out = replay(&path, &["--speed", "1000", "--poll-window-us", "200"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--poll-window-us"));
    // A partition of τ = 10 steps lasts 5 µs of wall time at speed 10⁵: no rollout fits.
    let out = replay(&path, &["--mode", "online", "--speed", "100000", "--wait", "event"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("not even one rollout"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = replay(&path, &["--mode", "online", "--steps", "0"]);
    assert_eq!(out.status.code(), Some(2));
    for addr in ["nohost", "127.0.0.1:99999", ":8765"] {
        let out = replay(&path, &["--foxglove", addr]);
        assert_eq!(out.status.code(), Some(2), "--foxglove {addr}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).contains("--foxglove"));
    }
    let zero_one = ["live", "--env", "HalfCheetah-v4", "--policy", "builtin", "--attack", "zero-one"];
    let out = zo(&[&zero_one[..], &["--threat", "obs", "--budget", "0"]].concat());
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("budget"), "{}", String::from_utf8_lossy(&out.stderr));
    // A Zero-One search needs its threat; the online loop has no paper protocol and no shadows.
    for (flags, named) in [
        (&["--budget", "10"][..], "--threat is required"),
        (&["--threat", "obs", "--protocol", "paper"][..], "--protocol paper"),
        (&["--threat", "obs", "--robust-draws", "2"][..], "--robust-draws"),
        (&["--threat", "obs", "--screen-taus", "300"][..], "--screen-taus"),
    ] {
        let out = zo(&[&zero_one[..], flags].concat());
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).contains(named), "{}", String::from_utf8_lossy(&out.stderr));
    }
    // The search's settings with a baseline are refused by name.
    for flag in [
        ["--optimizer", "cem"],
        ["--pgd", "targeted"],
        ["--continuation", "20"],
        ["--threat", "obs"],
        ["--lookahead", "5"],
        ["--screen-taus", "300"],
    ] {
        let live = ["live", "--env", "HalfCheetah-v4", "--policy", "builtin", "--attack", "random-jitter"];
        let out = zo(&[&live[..], &flag[..]].concat());
        assert_eq!(out.status.code(), Some(2), "{flag:?}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).contains(flag[0]), "{}", String::from_utf8_lossy(&out.stderr));
    }
    // A baseline schedule has no search to run online.
    let baseline = dir.join("baseline.json");
    let live = zo(&["live", "--env", "HalfCheetah-v4", "--policy", "builtin", "--attack", "random-jitter"]
        .into_iter()
        .chain(["--steps", "5", "--speed", "0", "--save-schedule", baseline.to_str().unwrap()])
        .collect::<Vec<_>>());
    assert!(live.status.success(), "{}", String::from_utf8_lossy(&live.stderr));
    let out = replay(&baseline, &["--mode", "online"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn live_zero_one_runs_the_search_online() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("live_zero_one");
    let applied = dir.join("applied.json");
    let out = report_of(&zo(&[
        "live",
        "--env",
        "HalfCheetah-v4",
        "--policy",
        "builtin",
        "--attack",
        "zero-one",
        "--threat",
        "obs",
        "--budget",
        "10",
        "--tau",
        "10",
        "--steps",
        "30",
        "--speed",
        "0",
        "--seed",
        "2",
        "--json",
        "--save-schedule",
        applied.to_str().unwrap(),
    ]));
    assert_eq!(out.run.mode, "online");
    // Receding horizon: what was applied replays offline to the run's total; partition 0's
    // plan and one re-plan per instant i < 28 (its plan starts at i + 2 < 30), each at the
    // full budget in lockstep.
    let replayed = offline_total("HalfCheetah-v4", Path::new("builtin"), &applied);
    assert_eq!(out.run.total_reward.to_bits(), replayed.to_bits(), "{out:?}");
    assert_eq!(out.run.online.as_ref().unwrap().budgets, vec![10; 29]);
    let saved: Value = serde_json::from_slice(&std::fs::read(&applied).unwrap()).unwrap();
    assert_eq!(saved["header"]["search"]["optimizer"], "cem");
    assert_eq!(saved["summary"]["total_reward"].as_f64(), Some(out.run.total_reward));
}

/// Imports a HalfCheetah checkpoint of the ATLA release into a bundle at `out`.
fn import_cheetah(atla: &Path, checkpoint: &str, out: &Path) -> PathBuf {
    let model = atla.join(checkpoint);
    let import =
        zo(&["import-atla", model.to_str().unwrap(), "--env", "HalfCheetah-v4", "--out", out.to_str().unwrap()]);
    assert!(import.status.success(), "{}", String::from_utf8_lossy(&import.stderr));
    out.to_path_buf()
}

/// `zo live` on HalfCheetah from seed 3 for 60 steps in lockstep, as JSON.
fn live_60(policy: &Path, attack: &str, extra: &[&str]) -> ReplayReport {
    let policy = policy.to_str().unwrap();
    let mut args = vec!["live", "--env", "HalfCheetah-v4", "--policy", policy, "--attack", attack];
    args.extend(["--steps", "60", "--seed", "3", "--speed", "0", "--json"]);
    args.extend(extra);
    report_of(&zo(&args))
}

#[test]
fn live_runs_each_baseline_in_real_time_equal_to_offline_bit_for_bit() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("live");
    let mut attacks = vec![("none", "open-loop"), ("random-obs", "open-loop"), ("alternating-jitter", "open-loop")];
    // Zhang's adversary runs online in the adversary process; it needs the ATLA release.
    let atla = zo_tests::atla_dir_or_skip("live_runs_each_baseline_in_real_time_equal_to_offline_bit_for_bit (Zhang)");
    let zhang = atla.as_ref().map(|atla| {
        let out = import_cheetah(atla, "PPO/attack-ppo-halfcheetah.model", &dir.join("zhang.onnx"));
        format!("zhang:{}", out.display())
    });
    if let Some(spec) = &zhang {
        attacks.push((spec.as_str(), "learned"));
    }
    let mut totals = vec![];
    for (attack, mode) in attacks {
        let saved = dir.join("live-schedule.json");
        let out = live_60(Path::new("builtin"), attack, &["--save-schedule", saved.to_str().unwrap()]);
        assert_eq!((out.run.mode.as_str(), out.run.steps), (mode, 60), "{attack}");
        // The schedule the run was derived from is a valid zo-schedule/1 that `zo eval`
        // replays to the live run's total.
        let offline = offline_total("HalfCheetah-v4", Path::new("builtin"), &saved);
        assert_total(&out, offline, attack);
        assert_eq!(out.run.offline_reward.to_bits(), offline.to_bits(), "{attack}");
        totals.push(out.run.total_reward);
    }
    // Every attack reached the loop; alternating offsets lower the reward even over 60 steps
    // (random δ need not, nor Zhang's adversary on a victim it was not trained against).
    assert!(totals[1..].iter().all(|&t| t != totals[0]), "an attack left the clean run unchanged: {totals:?}");
    assert!(totals[2] < totals[0], "alternating offsets did not lower the reward: {totals:?}");
    // On the victim it was trained against, Zhang's adversary does.
    if let (Some(spec), Some(atla)) = (&zhang, &atla) {
        let victim = import_cheetah(&atla, "PPO/model-ppo-halfcheetah.model", &dir.join("nominal.onnx"));
        let run = |attack: &str| {
            let saved = dir.join("live-victim-schedule.json");
            let out = live_60(&victim, attack, &["--save-schedule", saved.to_str().unwrap()]);
            assert_total(&out, offline_total("HalfCheetah-v4", &victim, &saved), attack);
            out.run.total_reward
        };
        let (clean, attacked) = (run("none"), run(spec));
        assert!(attacked < clean, "Zhang on its own victim: {attacked} vs clean {clean}");
    }

    for (args, needle) in [
        (vec!["--attack", "bogus"], "--attack bogus"),
        (vec!["--attack", "random-jitter", "--eps", "0.1"], "--eps"),
        (vec!["--attack", "zhang:/no/such/adversary.onnx"], "adversary.onnx"),
        (vec!["--steps", "0"], "--steps 0"),
    ] {
        let mut full = vec!["live", "--env", "HalfCheetah-v4", "--policy", "builtin", "--speed", "0"];
        full.extend(args.iter().copied());
        let out = zo(&full);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// How many of the run's processes (started by the zo with this pid) are running.
fn session_processes(zo_pid: u32) -> usize {
    let out = Command::new("pgrep").args(["-f", "--", &format!("--session {zo_pid}-")]).output().unwrap();
    assert!(matches!(out.status.code(), Some(0 | 1)), "pgrep failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).lines().count()
}

/// Waits (up to 10 s) until the run's three processes are up.
fn wait_for_the_three(zo_pid: u32) {
    let t = Instant::now();
    while session_processes(zo_pid) < 3 {
        assert!(t.elapsed() < Duration::from_secs(10), "the three processes did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_killed_zo_leaves_a_readable_recording_and_no_processes() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("live_sigkill");
    let mcap = dir.join("cut.mcap");
    let part = mcap.with_extension("mcap.part");
    let _ = std::fs::remove_file(&part);
    let mut child = Command::new(zo_path())
        .args(["live", "--env", "HalfCheetah-v4", "--policy", "builtin", "--speed", "1"])
        .args(["--mcap", mcap.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let zo_pid = child.id();
    let running = || session_processes(zo_pid);
    wait_for_the_three(zo_pid);
    std::thread::sleep(Duration::from_millis(1200));
    child.kill().unwrap(); // SIGKILL: zo gets no chance to stop anything or finish the file
    child.wait().unwrap();
    let t = Instant::now();
    while running() > 0 {
        assert!(t.elapsed() < Duration::from_secs(2), "processes still running after zo was killed");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(part.exists() && !mcap.exists(), "a killed run leaves its .part file");
    // Everything up to the last 100 ms flush reads back, the scene included.
    if let Some(check) = read_mcap("a_killed_zo_leaves_a_readable_recording", &part, true) {
        let states = check["messages"]["/plant/state"].as_u64().unwrap_or(0);
        assert!(states > 5 && states < 1000, "{states} states recorded: {check}");
        assert_eq!(check["messages"]["/scene"], 1, "{check}");
        assert_eq!(check["summary"], false);
    }
}

/// Every stop signal a user's tools send — SIGINT from Ctrl-C (to the terminal's whole
/// process group), SIGTERM (`kill`, `timeout`, systemd, `docker stop`), SIGHUP (a closed
/// terminal) — stops all three processes, reaps each of them before zo exits (no zombie is
/// left), finishes the MCAP file, and is named in zo's message.
#[test]
fn every_stop_signal_stops_all_three_reaps_them_and_leaves_a_finished_mcap() {
    use std::os::unix::process::CommandExt;
    let _alone = require_process_binaries();
    let dir = scratch_dir("live_signals");
    for (signal, to_group) in [("INT", true), ("TERM", false), ("HUP", false)] {
        let mcap = dir.join(format!("{signal}.mcap"));
        let _ = std::fs::remove_file(&mcap);
        // 1000 steps at speed 1 would take 50 s. zo leads its own process group, as a
        // shell's foreground job does, so Ctrl-C can be sent the way a terminal sends it.
        let child = Command::new(zo_path())
            .args(["live", "--env", "HalfCheetah-v4", "--policy", "builtin", "--speed", "1"])
            .args(["--mcap", mcap.to_str().unwrap()])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .process_group(0)
            .spawn()
            .unwrap();
        let zo_pid = child.id();
        let running = || session_processes(zo_pid);
        wait_for_the_three(zo_pid);
        let children = Command::new("pgrep").args(["-P", &zo_pid.to_string()]).output().unwrap();
        let children: Vec<String> = String::from_utf8_lossy(&children.stdout).lines().map(String::from).collect();
        assert!(children.len() >= 3, "SIG{signal}: zo's children {children:?}");
        std::thread::sleep(Duration::from_millis(800));
        let target = if to_group { format!("-{zo_pid}") } else { zo_pid.to_string() };
        let sent = Command::new("kill").args([&format!("-{signal}"), "--", &target]).status().unwrap();
        assert!(sent.success());
        let t = Instant::now();
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(t.elapsed() < Duration::from_secs(3), "SIG{signal}: zo took {:?} to stop", t.elapsed());
        assert_eq!(out.status.code(), Some(1), "SIG{signal}: {stderr}");
        assert!(stderr.contains(&format!("interrupted by SIG{signal}")), "SIG{signal}: {stderr}");
        assert!(!stderr.contains("exited early"), "SIG{signal}: a child was blamed: {stderr}");
        assert_eq!(running(), 0, "processes left running after SIG{signal}");
        for pid in &children {
            assert!(!Path::new(&format!("/proc/{pid}")).exists(), "SIG{signal}: child {pid} was not reaped by zo");
        }
        assert!(!mcap.with_extension("mcap.part").exists(), "SIG{signal}: the recording was not finished");
        if let Some(check) = read_mcap("every_stop_signal_stops_all_three", &mcap, false) {
            let states = check["messages"]["/plant/state"].as_u64().unwrap_or(0);
            assert!(states > 0 && states < 1000, "SIG{signal}: {states} states recorded");
            assert_eq!(check["summary"], true, "SIG{signal}");
        }
    }
}

/// A run killed outright (SIGKILL, at 20 seeded instants) leaves a `.part` that `zo recover`
/// turns into an indexed recording: the official indexed reader opens it, with its summary,
/// and it holds exactly what the official streaming reader reads from the `.part` before the
/// torn end (every message of every complete chunk, the metadata), topic by topic and sequence
/// by sequence. A second recovery to the same OUT, and a file that is not MCAP, exit 2.
#[test]
fn a_killed_runs_part_file_recovers_every_complete_chunk() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("recover_killed");
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let (mut recovered, mut checked) = (0, 0);
    for kill in 0..20 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let after = Duration::from_millis(state % 3000);
        let mcap = dir.join(format!("killed-{kill}.mcap"));
        let part = mcap.with_extension("mcap.part");
        for p in [&mcap, &part] {
            let _ = std::fs::remove_file(p);
        }
        let mut child = Command::new(zo_path())
            .args(["live", "--env", "Hopper-v4", "--policy", "builtin", "--steps", "3000", "--speed", "1"])
            .args(["--mcap", mcap.to_str().unwrap()])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // The instant is counted from the recording's start (the offline episode runs first).
        let t = Instant::now();
        while !part.exists() && t.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(after);
        child.kill().unwrap();
        child.wait().unwrap();
        // The three processes end with their parent (PR_SET_PDEATHSIG); let them.
        let t = Instant::now();
        while session_processes(child.id()) > 0 && t.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(!mcap.exists(), "kill {kill}: a killed run cannot have finished its file");
        if !part.exists() {
            continue;
        }
        let out = zo(&["recover", part.to_str().unwrap(), "--json"]);
        if out.status.code() == Some(2) {
            let said = String::from_utf8_lossy(&out.stderr);
            assert!(said.contains("no complete MCAP record"), "kill {kill} after {after:?}: {said}");
            continue;
        }
        assert!(out.status.success(), "kill {kill}: {}", String::from_utf8_lossy(&out.stderr));
        recovered += 1;
        let typed: zo_tools::reports::RecoverReport = crate::common::typed(&out);
        assert_eq!(typed.out, mcap);
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        let again = zo(&["recover", part.to_str().unwrap()]);
        assert_eq!(again.status.code(), Some(2), "kill {kill}: OUT exists, nothing may be overwritten");
        let (Some(streamed), Some(indexed)) = (
            read_mcap("a_killed_runs_part_file_recovers", &part, true),
            read_mcap("a_killed_runs_part_file_recovers", &mcap, false),
        ) else {
            continue;
        };
        checked += 1;
        // The writer writes whole records: the streaming reader ends at a record's end.
        assert_eq!(streamed["torn_tail_bytes"], 0, "kill {kill} after {after:?}: the .part ends inside a record");
        assert_eq!(indexed["summary"], true, "kill {kill}: the recovered file has its summary");
        assert_eq!(indexed["messages"], streamed["messages"], "kill {kill} after {after:?}: per-topic counts");
        for key in ["first_seq", "last_seq", "metadata", "schemas"] {
            assert_eq!(indexed[key], streamed[key], "kill {kill}: {key}");
        }
        let total: u64 = indexed["messages"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(report["messages"].as_u64(), Some(total), "kill {kill}");
    }
    assert!(recovered >= 15, "only {recovered} of 20 killed runs had a recording to recover");
    eprintln!("{recovered} of 20 killed runs recovered, {checked} read back by the official readers");
    let not_mcap = dir.join("not.mcap.part");
    std::fs::write(&not_mcap, b"not a recording").unwrap();
    let out = zo(&["recover", not_mcap.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not an MCAP file"));
    assert!(!dir.join("not.mcap").exists(), "nothing is written for bad input");
}

/// Starts `zo live` on Hopper at speed 1 with `--foxglove 127.0.0.1:0` and `extra`, and
/// returns it with the ws:// address it printed (port 0: a free one).
fn live_with_foxglove(steps: &str, extra: &[&str]) -> (std::process::Child, String, std::thread::JoinHandle<String>) {
    let mut child = Command::new(zo_path())
        .args(["live", "--env", "Hopper-v4", "--policy", "builtin", "--steps", steps, "--speed", "1"])
        .args(["--foxglove", "127.0.0.1:0", "--json"])
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut url = None;
    let t = Instant::now();
    while url.is_none() && t.elapsed() < Duration::from_secs(20) {
        let mut line = String::new();
        if std::io::BufRead::read_line(&mut stderr, &mut line).unwrap() == 0 {
            break;
        }
        url = line.split_whitespace().find(|w| w.starts_with("ws://")).map(str::to_string);
    }
    // Keep draining stderr (a closed pipe would fail zo's next message), for diagnostics.
    let rest = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut text);
        text
    });
    (child, url.expect("zo printed no ws:// address"), rest)
}

/// The independent client's report after it got at least the given messages per topic.
fn foxglove_client(python: &Path, url: &str, wants: &[&str]) -> Value {
    let client = Command::new(python)
        .arg(zo_tests::repo_root().join("tests/references/foxglove_ws_client.py"))
        .arg(url)
        .args(wants)
        // Read on until the run ends: the server must say goodbye with a close frame.
        .args(["--timeout", "60", "--until-close"])
        .output()
        .unwrap();
    let got: Value = serde_json::from_slice(&client.stdout)
        .unwrap_or_else(|e| panic!("client printed no report ({e}): {}", String::from_utf8_lossy(&client.stderr)));
    assert!(client.status.success(), "too few messages: {got}");
    got
}

#[test]
fn foxglove_live_view_serves_the_run_while_the_mcap_is_written() {
    let _alone = require_process_binaries();
    let Some(python) = reference_python_or_skip("foxglove_live_view") else { return };
    let dir = scratch_dir("live_foxglove");
    let mcap = dir.join("live.mcap");
    let _ = std::fs::remove_file(&mcap);
    // 1500 steps of 8 ms: 12 s, time enough to connect and subscribe.
    let saved = dir.join("live-schedule.json");
    let (child, url, stderr) =
        live_with_foxglove("1500", &["--mcap", mcap.to_str().unwrap(), "--save-schedule", saved.to_str().unwrap()]);
    let got = foxglove_client(
        &python,
        &url,
        &["/plant/state=50", "/scene=1", "/plant/transforms=10", "/adversary/observation=10"],
    );
    assert_eq!(got["server"], "zo");
    assert_eq!(got["subprotocol"], "foxglove.sdk.v1", "{got}");
    // A close frame arrived (the SDK's carries no status code: 1005 on the client's side).
    assert!(got["close"]["code"].is_u64(), "the server ended without a close frame: {got}");
    let state = &got["last"]["/plant/state"];
    assert!(state["reward"].is_number() && state["observation"].as_array().unwrap().len() == 11, "{state}");
    // The scene a live client gets is the robot: one entity per Hopper geom.
    let plant = plant_sim::AnyPlant::new(plant_sim::EnvId::HopperV4).unwrap();
    let entities = got["last"]["/scene"]["entities"].as_array().unwrap();
    let robot = entities.iter().filter(|e| !e["id"].as_str().unwrap().starts_with("ghost/")).count();
    assert_eq!(robot, plant.visuals().len());
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr.join().unwrap());
    let summary = report_of(&out);
    assert_eq!(summary.run.steps, 1500);
    assert_total(&summary, offline_total("Hopper-v4", Path::new("builtin"), &saved), "live with Foxglove");
    // The MCAP asked for at the same time is complete.
    if let Some(check) = read_mcap("foxglove_live_view", &mcap, false) {
        assert_eq!(check["summary"], true);
        assert_eq!(check["messages"]["/controller/action"], 1500);
        // The scene, and its resends for live clients that join late (the sinks share it).
        assert!(check["messages"]["/scene"].as_u64().unwrap() >= 1);
    }
}

#[test]
fn foxglove_live_view_alone_needs_no_mcap() {
    let _alone = require_process_binaries();
    let Some(python) = reference_python_or_skip("foxglove_live_view_alone") else { return };
    let (child, url, stderr) = live_with_foxglove("600", &[]);
    let got = foxglove_client(&python, &url, &["/plant/state=20", "/scene=1"]);
    assert_eq!(got["last"]["/plant/state"]["observation"].as_array().unwrap().len(), 11);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr.join().unwrap());
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["steps"], 600);
    assert!(summary["mcap"].is_null());
}

#[test]
fn a_dubins_recording_draws_both_aircraft_the_circles_and_their_trails() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_dubins_scene");
    let mcap = dir.join("dubins.mcap");
    let schedule = zo_tests::repo_root().join("docs/results/dubins/schedule-obs-eps0.3-seed0.json");
    // Every step's pose (a lockstep run lasts a moment: at display rate it would hold two).
    let out = report_of(&replay(&schedule, &["--speed", "0", "--scene-hz", "0", "--mcap", mcap.to_str().unwrap()]));
    assert_total(&out, offline_total("DubinsRejoin", Path::new("builtin"), &schedule), "Dubins replay");
    let Some(check) = read_mcap("a_dubins_recording_draws", &mcap, false) else { return };
    let scene = check["scene"].as_array().unwrap();
    let ids: Vec<&str> = scene.iter().map(|e| e["id"].as_str().unwrap()).collect();
    assert_eq!(&ids[..4], ["lead/lead", "wingman/wingman", "rejoin_region/rejoin_region", "lead/collision_radius"]);
    assert_eq!(scene[0]["primitives"]["arrows"], 1);
    assert_eq!(scene[2]["primitives"]["lines"], 1);
    // The trails: world-frame line strips for both aircraft, updated as they fly.
    let trails = ids.iter().filter(|i| i.starts_with("trail/")).count();
    assert!(trails >= 4 && trails % 2 == 0, "{ids:?}");
    for e in scene {
        let frame = e["frame_id"].as_str().unwrap();
        assert!(frame == "world" || check["frames"].get(frame).is_some(), "{frame} is not in the transform tree");
    }
    // The layout holds for the other plant family too.
    check_layout(&check);
}

/// A recording of format 1 (JSON messages with JSON Schemas, before zo-recording/2: the one
/// committed with the DubinsRejoin study) still reads: every message decoded and validated.
#[test]
fn a_json_recording_of_format_1_still_reads() {
    let dir = scratch_dir("mcap_format_1");
    let old = dir.join("format-1.mcap");
    std::fs::copy(zo_tests::repo_root().join("docs/results/dubins/replay-obs-eps0.3-seed0.mcap"), &old).unwrap();
    let Some(check) = read_mcap("a_json_recording_of_format_1_still_reads", &old, false) else { return };
    assert_eq!(check["summary"], true);
    assert!(check["metadata"].get("zo.recording").is_none(), "format 1 has no version record");
    for (topic, encoding) in check["encodings"].as_object().unwrap() {
        assert_eq!(encoding, "json", "{topic}");
    }
    assert_eq!(check["messages"]["/plant/state"], 21, "{check}");
    assert!(check["schedule"]["summary"]["total_reward"].is_number(), "{check}");
}

/// The online attack at the settings a user gets: `zo optimize` with only --env --policy
/// --threat (budget 1500, CEM, the look-ahead), replayed online on a faithful loop at speed
/// 1, where each search's budget is fitted to the wall time a partition has — remainders a
/// CEM generation once could not take. The episode runs to the end; no latency is asserted.
#[test]
fn online_at_speed_1_with_the_defaults_runs_to_the_end() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("replay_online_defaults");
    let path = dir.join("defaults.json");
    let p = path.to_str().unwrap();
    let args = ["optimize", "--env", "HalfCheetah-v4", "--policy", "builtin", "--threat", "obs", "--steps", "60"];
    let _: OptimizeReport = crate::common::typed(&zo(&[&args[..], &["--seed", "0", "--out", p, "--json"]].concat()));
    let applied = dir.join("applied.json");
    let run = ["--mode", "online", "--actuation", "faithful", "--speed", "1", "--save-schedule"];
    let out = report_of(&replay(&path, &[&run[..], &[applied.to_str().unwrap()]].concat()));
    assert_eq!(out.run.steps, 60, "{out:?}");
    // Partition 0 is planned before the run, then one re-plan per instant i whose plan starts
    // before the end (i + 2 < 60: 58); a plan that came after a later one is not reported.
    let budgets = &out.run.online.as_ref().unwrap().budgets;
    assert!((1..=59).contains(&budgets.len()), "{out:?}");
    assert!(budgets.iter().all(|b| (1..=1500).contains(b)), "{out:?}");
    // The record the adversary spooled to disk during the run is the schedule it wrote, and
    // nothing of the spool is left beside it.
    let saved: Value = serde_json::from_slice(&std::fs::read(&applied).unwrap()).unwrap();
    assert_eq!(saved["summary"]["steps"], 60);
    assert_eq!(saved["summary"]["total_reward"].as_f64(), Some(out.run.total_reward));
    assert_eq!(saved["steps"]["target"].as_array().unwrap().len(), 60);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// `zo bench realtime --quick`: the floor rings (shared memory and iceoryx2, three
/// processes each) and the loop at each rate run, and every ratio is a number.
#[test]
fn bench_realtime_quick_runs_every_rate() {
    let _alone = require_process_binaries();
    let report: zo_tools::reports::BenchRealtimeReport =
        crate::common::typed(&zo(&["bench", "realtime", "--quick", "--json"]));
    let rows = &report.realtime;
    assert_eq!(rows.iter().map(|r| r.rate_hz).collect::<Vec<_>>(), [1000, 125, 20]);
    for r in rows {
        assert_eq!((r.floor_shm.transport.as_str(), r.floor_iceoryx2.transport.as_str()), ("shm", "iceoryx2"));
        for floor in [&r.floor_shm, &r.floor_iceoryx2] {
            assert!(floor.hop_us.p50 > 0.0 && floor.chain_us.p50 > 0.0, "{r:?}");
        }
        for ratio in [&r.loop_over_shm, &r.loop_over_iceoryx2] {
            let all = ratio.hop.iter().chain(&ratio.actuation_vs_chain);
            assert!(all.clone().all(|v| v.is_some_and(f64::is_finite)), "{r:?}");
        }
    }
    let bad = zo(&["bench", "realtime", "--rates", "50"]);
    assert_eq!(bad.status.code(), Some(2), "{}", String::from_utf8_lossy(&bad.stderr));
}

#[test]
fn poses_are_recorded_at_display_rate_and_every_state_at_every_step() {
    let _alone = require_process_binaries();
    let dir = scratch_dir("scene_rate");
    let mcap = dir.join("run.mcap");
    // 250 Hopper steps of 8 ms: 2 s of wall time, 60 poses at the default 30 a second.
    let out = report_of(&zo(&[
        "live",
        "--env",
        "Hopper-v4",
        "--policy",
        "builtin",
        "--steps",
        "250",
        "--speed",
        "1",
        "--mcap",
        mcap.to_str().unwrap(),
        "--json",
    ]));
    let wall = out.run.wall_s;
    let Some(check) = read_mcap("poses_are_recorded_at_display_rate_and_every_state_at_every_step", &mcap, false)
    else {
        return;
    };
    let m = &check["messages"];
    let poses = m["/plant/transforms"].as_u64().unwrap();
    let most = (30.0 * wall) as u64 + 5;
    assert!((wall as u64 * 10..=most).contains(&poses), "{poses} poses in {wall} s: {check}");
    let steps = out.run.steps as u64;
    assert!(m["/plant/state"].as_u64().unwrap() >= steps + 1, "{check}");
    assert_eq!(m["/controller/action"], steps, "{check}");
    let bad = zo(&[
        "live",
        "--env",
        "Hopper-v4",
        "--policy",
        "builtin",
        "--scene-hz",
        "-1",
        "--mcap",
        mcap.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--scene-hz -1"));
}
