//! `zo optimize` and `zo eval --attack …` as a user runs them: the schedule written by one
//! replays bit for bit in the other, and bad input exits 2 with nothing written.

use std::path::Path;
use std::process::Output;

use crate::common::{typed, zo};
use serde_json::Value;
use zo_tests::scratch_dir;
use zo_tools::reports::{EvalReport, OptimizeReport};

fn search_of(out: &Output) -> OptimizeReport {
    typed(out)
}

fn eval_of(out: &Output) -> EvalReport {
    typed(out)
}

fn optimize(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["optimize", "--env", "HalfCheetah-v4", "--policy", "builtin", "--tau", "10", "--budget", "20"];
    args.extend(["--steps", "30", "--seed", "2", "--out", out.to_str().unwrap(), "--json"]);
    args.extend(extra);
    zo(&args)
}

fn eval(attack: &str, extra: &[&str]) -> Output {
    let mut args = vec!["eval", "--env", "HalfCheetah-v4", "--policy", "builtin", "--attack", attack, "--json"];
    args.extend(extra);
    zo(&args)
}

#[test]
fn optimize_then_eval_replays_the_schedule_bit_for_bit() {
    let dir = scratch_dir("optimize_replay");
    for threat in ["obs", "time", "obs+time"] {
        let path = dir.join(format!("{threat}.json"));
        let out = optimize(&path, &["--threat", threat, "--pgd", "directional"]);
        // The typed report reads every field back (it refuses unknown ones), and prints the
        // very bytes the command did.
        let run = search_of(&out);
        assert_eq!((run.threat.as_str(), run.tau, run.budget, run.seed), (threat, 10, 20, 2));
        // Three partitions of 20 rollouts, plus the alternating prior's two for obs+time (on
        // HalfCheetah the time threat alone runs without the prior by default).
        let prior = if threat == "obs+time" { 2 } else { 0 };
        assert_eq!(run.rollouts, 3 * (20 + prior));
        let fraction = run.physics_fraction;
        assert!(fraction > 0.0 && fraction <= 1.0, "physics_fraction {fraction}");
        let replayed = eval_of(&eval(&format!("schedule:{}", path.display()), &[]));
        let (want, got) = (run.total_reward, replayed.mean);
        assert_eq!(got.to_bits(), want.to_bits(), "{threat}: replay {got} ≠ optimize {want}");
        assert_eq!((replayed.steps[0], replayed.seeds[0]), (run.steps, 2));
    }
}

#[test]
fn jitter_baselines_run_from_eval() {
    let clean = eval_of(&eval("none", &["--seeds", "1", "--steps", "200"]));
    for attack in ["random-jitter", "alternating-jitter"] {
        let out = eval_of(&eval(attack, &["--seeds", "1", "--steps", "200"]));
        assert_eq!(out.eps, None);
        assert!(out.mean < clean.mean, "{attack} did not lower the reward");
    }
}

/// Exit 2, a message naming `needle`, and no file at `out`.
fn refused(out: &Output, needle: &str, path: &Path) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "expected exit 2 ({needle}), got {:?}: {stderr}", out.status);
    assert!(stderr.contains(needle), "message lacks {needle:?}: {stderr}");
    assert!(!path.exists(), "{} was written despite bad input", path.display());
}

/// Only the required flags: the header line says so and the schedule records the strongest
/// measured configuration (CEM with the authors' tunables, directional PGD ×2 of step ε).
#[test]
fn the_defaults_are_announced_and_recorded_in_the_schedule_header() {
    let dir = scratch_dir("optimize_defaults");
    let path = dir.join("s.json");
    // Only the required flags (and a short episode), then `extra`; the header's search part.
    let run = |extra: &[&str]| {
        let mut args = vec!["optimize", "--env", "HalfCheetah-v4", "--policy", "builtin", "--threat", "obs"];
        args.extend(["--steps", "3", "--out", path.to_str().unwrap()]);
        args.extend(extra);
        let out = zo(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let header: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        (String::from_utf8_lossy(&out.stdout).into_owned(), header["header"]["search"].clone())
    };
    let (stdout, search) = run(&[]);
    assert!(stdout.contains("the defaults: the strongest measured"), "{stdout}");
    assert!(stdout.contains("cem (15 generations of 100, 15 % elites"), "{stdout}");
    assert_eq!(search["optimizer"], "cem");
    assert_eq!(search["budget"], 1500);
    assert_eq!(search["objective"], "reward+upright+velocity(penalty=10,weight=5)");
    let cem = &search["cem"];
    assert_eq!((cem["generations"].as_u64(), cem["elite_fraction"].as_f64()), (Some(15), Some(0.15)));
    assert_eq!((cem["smoothing"].as_f64(), cem["min_std"].as_f64()), (Some(1.0), Some(0.04)));
    assert_eq!(search["pgd"]["mode"], "directional");
    assert_eq!(search["pgd"]["iterations"], 2);
    assert!(search.get("warm_start").is_none() && search.get("cma").is_none());

    // Any search setting changed: no claim to be the defaults; CMA-ES records its own.
    let (stdout, search) = run(&["--budget", "20", "--optimizer", "cma-es", "--warm-start", "previous"]);
    assert!(!stdout.contains("the defaults"), "{stdout}");
    assert_eq!(search["optimizer"], "cma-es");
    assert_eq!(search["cma"]["initial_sigma"], 0.5);
    assert_eq!(search["warm_start"], "previous");
    assert!(search.get("cem").is_none());

    // The continuation: announced, recorded, no claim to be the defaults.
    let (stdout, search) = run(&["--budget", "8", "--continuation", "5"]);
    assert!(!stdout.contains("the defaults") && stdout.contains("5-step clean continuation"), "{stdout}");
    assert_eq!(search["continuation"], 5);

    // Partition lengths screened beside τ: each candidate's τ recorded, the kept one's τ in
    // the header, its episode in the summary line.
    let (stdout, search) = run(&["--budget", "4", "--screen-taus", "1,7"]);
    assert!(stdout.contains("objective screen at budget 4") && stdout.contains(" at τ = 7 "), "{stdout}");
    let taus: Vec<u64> =
        search["screen"]["candidates"].as_array().unwrap().iter().map(|c| c["tau"].as_u64().unwrap()).collect();
    assert_eq!(taus, [20, 1, 7], "τ first, then the screened ones, the one fixed objective at each");
    assert!([1, 7, 20].contains(&search["tau"].as_u64().unwrap()), "{search}");
    assert_eq!(search["lookahead"], search["tau"], "HalfCheetah's one-partition look-ahead scales with the kept τ");
    let fixed = "objective reward+upright+velocity(penalty=10,weight=5) (screening reward+upright+velocity";
    assert!(stdout.contains(fixed), "one objective over τs is named, not `auto`: {stdout}");
    assert!(stdout.contains(&format!("kept reward+upright+velocity(penalty=10,weight=5) at τ = {}", search["tau"])));
}

/// A feed-forward Hopper victim under obs screens τ = 20 and 300 with both objectives when
/// τ is not given (with a fixed `--objective`, that one at both); a given τ or
/// `--screen-taus none` is not screened.
#[test]
fn a_feed_forward_hopper_victim_screens_its_partition_length_unless_tau_is_given() {
    let dir = scratch_dir("optimize_screen_taus");
    let path = dir.join("s.json");
    let screen = |extra: &[&str]| -> Vec<(bool, Option<u64>)> {
        let mut args = vec!["optimize", "--env", "Hopper-v4", "--policy", "builtin", "--threat", "obs"];
        args.extend(["--steps", "6", "--budget", "3", "--out", path.to_str().unwrap()]);
        args.extend(extra);
        let out = zo(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let s: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let c = s["header"]["search"]["screen"]["candidates"].as_array().unwrap().clone();
        c.iter()
            .map(|c| (c["objective"].as_str().unwrap().starts_with("reward+failure+margin"), c["tau"].as_u64()))
            .collect()
    };
    // The fall objective first, then the plain reward, at each τ.
    let both = |t| [(true, t), (false, t)];
    let want: Vec<_> = both(Some(20)).into_iter().chain(both(Some(300))).collect();
    assert_eq!(screen(&[]), want);
    assert_eq!(screen(&["--tau", "20"]), both(None), "a given τ: only the objectives are screened");
    assert_eq!(screen(&["--screen-taus", "none"]), both(None), "`none`: τ is not screened");
    let fixed = screen(&["--objective", "reward"]);
    assert_eq!(fixed, [(false, Some(20)), (false, Some(300))], "a fixed objective still screens Hopper's τ");
}

#[test]
fn bad_optimize_input_exits_2_and_writes_nothing() {
    let dir = scratch_dir("optimize_bad");
    let out = dir.join("s.json");
    let o = |extra: &[&str]| optimize(&out, extra);
    refused(&o(&["--threat", "obs", "--eps", "0"]), "--eps", &out);
    refused(&o(&["--threat", "obs", "--eps", "-0.1"]), "--eps", &out);
    refused(&o(&["--threat", "obs", "--tau", "0"]), "--tau", &out);
    refused(&o(&["--threat", "obs", "--screen-taus", "0"]), "--screen-taus 0", &out);
    refused(&o(&["--threat", "obs", "--screen-taus", "300,300"]), "300 is given twice", &out);
    refused(&o(&["--threat", "obs", "--screen-taus", "10"]), "τ is 10 already", &out);
    refused(&o(&["--threat", "obs", "--screen-taus", "long"]), "--screen-taus", &out);
    refused(&o(&["--threat", "obs", "--screen-taus", "300,none"]), "'none' is not a partition length", &out);
    refused(&o(&["--threat", "obs", "--budget", "0"]), "--budget", &out);
    refused(&o(&["--threat", "sideways"]), "threat", &out);
    refused(&o(&["--threat", "time", "--eps", "0.1"]), "--eps", &out);
    refused(&o(&["--threat", "time", "--search", "state"]), "--search state", &out);
    refused(&o(&["--threat", "obs", "--pgd-iters", "0"]), "--pgd-iters", &out);
    refused(&o(&["--threat", "obs", "--cem-elite", "0"]), "--cem-elite 0", &out);
    refused(&o(&["--threat", "obs", "--cem-smoothing", "1.5"]), "--cem-smoothing 1.5", &out);
    refused(&o(&["--threat", "obs", "--cem-min-std", "0.9"]), "--cem-min-std 0.9", &out);
    refused(&o(&["--threat", "obs", "--cem-generations", "0"]), "--cem-generations 0", &out);
    refused(&o(&["--threat", "obs", "--optimizer", "cma-es", "--cma-sigma", "-1"]), "--cma-sigma -1", &out);
    refused(&o(&["--threat", "obs", "--optimizer", "cma-es", "--cma-population", "1"]), "--cma-population 1", &out);
    refused(&o(&["--threat", "obs", "--optimizer", "sracos", "--warm-start", "previous"]), "--warm-start", &out);
    refused(
        &o(&["--threat", "obs", "--objective", "reward+velocity", "--velocity-weight", "-2"]),
        "--velocity-weight",
        &out,
    );
    let missing = dir.join("missing.onnx");
    let args = ["optimize", "--env", "HalfCheetah-v4", "--threat", "obs", "--out", out.to_str().unwrap()];
    refused(&zo(&[&args[..], &["--policy", missing.to_str().unwrap()]].concat()), "missing.onnx", &out);
    // A Hopper bundle against HalfCheetah: the env mismatch is caught before any work.
    let hopper = dir.join("hopper.onnx");
    std::fs::write(&hopper, controller::victims::builtin("Hopper-v4").unwrap()).unwrap();
    refused(&zo(&[&args[..], &["--policy", hopper.to_str().unwrap()]].concat()), "Hopper-v4", &out);
    let nowhere = dir.join("no/such/dir/s.json");
    refused(&optimize(&nowhere, &["--threat", "obs"]), "cannot write", &nowhere);
    let out = optimize(&dir, &["--threat", "obs"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is a directory"));
}

#[test]
fn tampered_or_foreign_schedules_are_refused() {
    let dir = scratch_dir("schedule_bad");
    let path = dir.join("s.json");
    search_of(&optimize(&path, &["--threat", "obs+time"]));
    let good: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let eps = good["header"]["eps"].as_f64().unwrap();
    let dt = good["header"]["dt"].as_f64().unwrap();
    let cases: Vec<(&str, Box<dyn Fn(&mut Value)>)> = vec![
        ("steps.delta[4][2]", Box::new(move |v| v["steps"]["delta"][4][2] = (eps * 1.001).into())),
        ("gamma[7]", Box::new(move |v| v["steps"]["gamma"][7] = (-0.6 * dt).into())),
        ("summary.total_reward", Box::new(|v| v["summary"]["total_reward"] = 1e6.into())),
        ("steps.target", Box::new(|v| v["steps"]["target"][0][0] = 1.5.into())),
        ("format", Box::new(|v| v["format"] = "zo-schedule/9".into())),
        ("sha256", Box::new(|v| v["header"]["policy_sha256"] = "0".repeat(64).into())),
        ("env", Box::new(|v| v["header"]["env"] = "Ant-v4".into())),
    ];
    for (needle, tamper) in cases {
        let mut v = good.clone();
        tamper(&mut v);
        let bad = dir.join("bad.json");
        std::fs::write(&bad, v.to_string()).unwrap();
        let out = eval(&format!("schedule:{}", bad.display()), &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{needle}: {stderr}");
        assert!(stderr.contains(needle), "{needle}: {stderr}");
    }
    std::fs::write(dir.join("garbled.json"), "{not json").unwrap();
    let out = eval(&format!("schedule:{}", dir.join("garbled.json").display()), &[]);
    assert_eq!(out.status.code(), Some(2));
}

/// Under `--protocol paper` (the authors' timing, their fall rules and choice of best), a
/// schedule replays bit for bit under that protocol and is refused under ours; the
/// protocol is recorded in the schedule, the timing-attacked period is 0.01 s steps.
#[test]
fn paper_protocol_schedules_replay_under_their_protocol_only() {
    let dir = scratch_dir("optimize_paper_protocol");
    for (env, threat) in [("HalfCheetah-v4", "obs+time"), ("Hopper-v4", "time")] {
        let path = dir.join(format!("{env}-{threat}.json"));
        let mut args = vec!["optimize", "--env", env, "--policy", "builtin", "--tau", "10", "--budget", "12"];
        args.extend(["--steps", "30", "--seed", "1", "--threat", threat, "--protocol", "paper"]);
        args.extend(["--pgd", "ce", "--out", path.to_str().unwrap(), "--json"]);
        let run = search_of(&zo(&args));
        assert_eq!(run.protocol, "paper");
        let schedule: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        let h = &schedule["header"];
        assert_eq!(
            (h["protocol"].as_str(), h["timestep"].as_f64(), h["integration"].as_str()),
            (Some("paper"), Some(0.01), Some("scaled"))
        );
        let gamma: Vec<f64> =
            schedule["steps"]["gamma"].as_array().unwrap().iter().map(|g| g.as_f64().unwrap()).collect();
        assert!(gamma.iter().skip(1).any(|g| *g != 0.0), "{env}: no offset was applied");
        let replay = |protocol: &str| {
            let attack = format!("schedule:{}", path.display());
            zo(&["eval", "--env", env, "--policy", "builtin", "--attack", &attack, "--protocol", protocol, "--json"])
        };
        let replayed = eval_of(&replay("paper"));
        let (want, got) = (run.total_reward, replayed.mean);
        assert_eq!(got.to_bits(), want.to_bits(), "{env} {threat}: replay {got} ≠ optimize {want}");
        let refused = replay("design");
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert_eq!(refused.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains("header.protocol") && stderr.contains("--protocol paper"), "{stderr}");
    }
}

#[test]
fn bad_protocol_input_exits_2_and_writes_nothing() {
    let dir = scratch_dir("optimize_bad_protocol");
    let out = dir.join("s.json");
    let o = |extra: &[&str]| optimize(&out, extra);
    refused(&o(&["--threat", "obs", "--protocol", "papers"]), "possible values: design, paper", &out);
    refused(
        &o(&["--threat", "time", "--protocol", "paper", "--timing", "exact"]),
        "--timing: exact under the paper protocol",
        &out,
    );
    refused(&o(&["--threat", "time", "--protocol", "paper", "--time-prior", "alternating"]), "--time-prior", &out);
    refused(&o(&["--threat", "obs", "--protocol", "paper", "--objective", "reward+failure"]), "--objective", &out);
    refused(&o(&["--threat", "obs", "--protocol", "paper", "--continuation", "20"]), "--continuation", &out);
    let dubins = ["optimize", "--env", "DubinsRejoin", "--policy", "builtin", "--threat", "obs", "--budget", "2"];
    refused(
        &zo(&[&dubins[..], &["--protocol", "paper", "--out", out.to_str().unwrap()]].concat()),
        "DubinsRejoin",
        &out,
    );
    let e = zo(&["eval", "--env", "DubinsRejoin", "--policy", "builtin", "--protocol", "paper", "--seeds", "0"]);
    assert_eq!(e.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&e.stderr).contains("--protocol paper"));
    let r = zo(&["rollout", "--env", "DubinsRejoin", "--seed", "0", "--random-actions", "0", "--protocol", "paper"]);
    assert_eq!(r.status.code(), Some(2));
}

/// `--robust-draws` and `--robust-latency` as a user gives them: the schedule records the
/// draws and the latency it was scored over, replays offline bit for bit, and is the same
/// for every `--threads`; a summary's percentiles are read from wherever it holds them; what
/// cannot describe a robust search exits 2 and writes nothing.
#[test]
fn robust_search_records_its_latency_and_refuses_what_it_cannot_use() {
    let dir = scratch_dir("optimize_robust");
    let summary = dir.join("live.json");
    let percentiles = r#"{"p50": 100.0, "p99": 300.0, "p999": 900.0, "max": 1500.0, "mean": 120.0}"#;
    std::fs::write(&summary, format!(r#"{{"total_reward": 1.0, "actuation_error_us": {percentiles}}}"#)).unwrap();
    let a = dir.join("a.json");
    let run = search_of(&optimize(
        &a,
        &["--threat", "obs", "--robust-draws", "2", "--robust-latency", summary.to_str().unwrap()],
    ));
    let schedule: Value = serde_json::from_str(&std::fs::read_to_string(&a).unwrap()).unwrap();
    let robust = &schedule["header"]["search"]["robust"];
    assert_eq!(robust["draws"], 2);
    assert_eq!(robust["latency_quantiles_s"][2], serde_json::json!([0.99, 300e-6]));
    assert_eq!(robust["latency_source"], summary.to_str().unwrap());
    let replayed = eval_of(&eval(&format!("schedule:{}", a.display()), &[]));
    assert_eq!(replayed.mean.to_bits(), run.total_reward.to_bits());
    assert_eq!(run.robust_draws, Some(2));
    let b = dir.join("b.json");
    search_of(&optimize(
        &b,
        &["--threat", "obs", "--robust-draws", "2", "--robust-latency", summary.to_str().unwrap(), "--threads", "1"],
    ));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "--threads changed the robust schedule");
    // The built-in latency when no file is given.
    let c = dir.join("c.json");
    search_of(&optimize(&c, &["--threat", "time", "--robust-draws", "1"]));
    let schedule: Value = serde_json::from_str(&std::fs::read_to_string(&c).unwrap()).unwrap();
    assert!(schedule["header"]["search"]["robust"]["latency_source"].as_str().unwrap().starts_with("built-in"));

    let out = dir.join("refused.json");
    let bad = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        p
    };
    let cases = [
        (bad("none.json", r#"{"total_reward": 1.0}"#), "no actuation_error_us"),
        (
            bad(
                "two.json",
                &format!(
                    r#"{{"a": {{"actuation_error_us": {percentiles}}}, "b": {{"actuation_error_us": {percentiles}}}}}"#
                ),
            ),
            "2 actuation_error_us records",
        ),
        (bad("text.json", "not json"), "not a JSON run summary"),
        (
            bad("falls.json", r#"{"actuation_error_us": {"p50": 100.0, "p99": 50.0, "p999": 900.0, "max": 1500.0}}"#),
            "must not decrease",
        ),
        (
            bad("negative.json", r#"{"actuation_error_us": {"p50": -1.0, "p99": 50.0, "p999": 900.0, "max": 1500.0}}"#),
            "≥ 0",
        ),
        (bad("nop99.json", r#"{"actuation_error_us": {"p50": 1.0, "p999": 900.0, "max": 1500.0}}"#), "no number p99"),
        (dir.join("missing.json"), "cannot read"),
    ];
    for (path, needle) in &cases {
        let args = ["--threat", "obs", "--robust-draws", "2", "--robust-latency", path.to_str().unwrap()];
        refused(&optimize(&out, &args), needle, &out);
    }
    refused(
        &optimize(&out, &["--threat", "obs", "--robust-latency", summary.to_str().unwrap()]),
        "robust scoring is off",
        &out,
    );
    refused(
        &optimize(&out, &["--threat", "obs", "--robust-draws", "2", "--protocol", "paper"]),
        "--robust-draws",
        &out,
    );
}
