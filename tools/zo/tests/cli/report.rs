//! `zo report paper --quick` on the paper's networks: the report has every row of the
//! three tables and both figures, every number in it is recomputed here from the episodes
//! it recorded, a resumed report runs only what is missing (and reruns it bit for bit),
//! and bad input exits 2 without touching the report.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::zo;
use serde_json::Value;
use zo_tests::{atla_dir_or_skip, scratch_dir, skip};
use zo_tools::strongest::SearchRecord;

fn quick(atla: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["report", "paper", "--quick", "--atla", atla.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    zo(&args)
}

fn ok(out: &Output) {
    assert!(out.status.success(), "zo report failed: {}", String::from_utf8_lossy(&out.stderr));
}

/// (key, seed) → (total reward, steps), read straight from runs.jsonl.
fn runs(dir: &Path) -> HashMap<(String, u64), (f64, u64, Vec<f64>)> {
    let text = std::fs::read_to_string(dir.join("runs.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            let rewards = v["rewards"].as_array().map_or(vec![], |a| a.iter().map(|x| x.as_f64().unwrap()).collect());
            (
                (v["key"].as_str().unwrap().to_string(), v["seed"].as_u64().unwrap()),
                (v["total_reward"].as_f64().unwrap(), v["steps"].as_u64().unwrap(), rewards),
            )
        })
        .collect()
}

/// Population mean and std, computed independently of the report's code.
fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    (m, (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt())
}

const LABELS: [(&str, &str, &str); 7] = [
    ("I", "clean", "clean"),
    ("I", "zhang", "Zhang et al."),
    ("I", "zero_one_obs", "Zero-One (observation)"),
    ("II", "random_jitter", "random jitter"),
    ("II", "alternating_jitter", "alternating jitter"),
    ("II", "zero_one_time", "Zero-One (time)"),
    ("III", "zero_one_combined", "Zero-One (obs + time)"),
];
const NETWORKS: [&str; 3] = ["Nominal", "ATLA", "ATLA-LSTM-SA"];

fn paper_mean(env: &str, network: &str, column: &str) -> f64 {
    let csv = std::fs::read_to_string(zo_tests::repo_root().join("tools/zo/src/report/paper_tables.csv")).unwrap();
    csv.lines()
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|f| f[1] == env && f[2] == network && f[4] == column)
        .map(|f| f[5].parse().unwrap())
        .unwrap()
}

/// A report's report.json, read into its typed form (every field checked, written back to
/// the very bytes).
fn paper_report(dir: &std::path::Path) -> zo_tools::reports::PaperReport {
    crate::common::typed_text(&std::fs::read_to_string(dir.join("report.json")).unwrap())
}

#[test]
fn quick_report_has_every_row_and_every_number_comes_from_its_runs() {
    let Some(atla) = atla_dir_or_skip("quick_report_has_every_row_and_every_number_comes_from_its_runs") else {
        return;
    };
    let dir = scratch_dir("report_quick");
    ok(&quick(&atla, &dir, &[]));
    let runs = runs(&dir);
    let report = paper_report(&dir);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert_eq!((report.pending, report.runs), (0, runs.len()));

    let rows = &report.rows;
    assert_eq!(rows.len(), NETWORKS.len() * LABELS.len(), "one row per network × column");
    let seeds = [0u64, 1];
    let stats = |key: &str| {
        let xs: Vec<f64> = seeds.iter().map(|&s| runs[&(key.to_string(), s)].0).collect();
        mean_std(&xs)
    };
    let mut md_rows = 0;
    for network in NETWORKS {
        let clean_key = format!("HalfCheetah-v4/{network}/clean");
        let (clean, _) = stats(&clean_key);
        for (table, column, label) in LABELS {
            let key = format!("HalfCheetah-v4/{network}/{column}");
            let row = rows.iter().find(|r| r.key == key).unwrap_or_else(|| panic!("no row {key}"));
            assert_eq!(row.table, table);
            let (m, s) = stats(&key);
            assert_eq!(row.mean.unwrap().to_bits(), m.to_bits(), "{key} mean");
            assert_eq!(row.std.unwrap().to_bits(), s.to_bits(), "{key} std");
            for p in &row.per_seed {
                let run = &runs[&(key.clone(), p.seed)];
                assert_eq!(p.total_reward.to_bits(), run.0.to_bits());
                assert_eq!(p.steps as u64, run.1);
            }
            let paper = paper_mean("HalfCheetah", network, column);
            assert_eq!(row.paper_mean, paper);
            let damage = (column != "clean").then(|| (clean - m) / clean);
            assert_eq!(row.damage, damage, "{key} damage");
            let zero_one = column.starts_with("zero_one");
            assert_eq!(row.as_damaging_as_paper, zero_one.then_some(m <= paper), "{key}");
            // Two seeds: compared, never judged.
            assert!(row.verdict.is_none(), "{key}: a verdict from 2 seeds");
            if let Some(z) = row.z {
                assert_eq!(z < 0.0, m < paper, "{key}: z {z} against {m} − {paper}");
            }
            // The Markdown line shows exactly these numbers.
            let pct = damage.map_or("—".to_string(), |d| format!("{:.0}%", 100.0 * d));
            let line = format!("| HalfCheetah | {network} | {label} | {m:.1} ± {s:.1} | 2/2 | {paper:.0} ± ");
            let found = md.lines().find(|l| l.starts_with(&line)).unwrap_or_else(|| panic!("report.md lacks «{line}»"));
            assert_eq!(found.split(" | ").nth(6), Some(pct.as_str()), "{found}");
            md_rows += 1;
        }
    }
    // No other table rows (every number shown is one checked above).
    let table_lines = md.lines().filter(|l| l.starts_with("| HalfCheetah |")).count();
    assert_eq!(table_lines, md_rows);

    let sweep = &report.tau_sweep;
    assert_eq!(sweep.iter().map(|s| s.tau).collect::<Vec<_>>(), [5, 10, 20]);
    for s in sweep {
        let (m, sd) = stats(&s.key);
        assert_eq!(s.mean.unwrap().to_bits(), m.to_bits(), "{}", s.key);
        assert!(md.contains(&format!("| {} | {m:.1} ± {sd:.1} | 2/2 |", s.tau)), "report.md lacks τ {}", s.tau);
    }
    assert_eq!(sweep[2].key, "HalfCheetah-v4/Nominal/zero_one_obs", "τ = 20 is Table I's own row");

    assert_eq!(report.traces.len(), 4);
    for t in &report.traces {
        let run = &runs[&(t.key.clone(), 0)];
        let cumulative = &t.cumulative_reward;
        assert_eq!(cumulative.len() as u64, run.1, "{}: one point per step", t.name);
        assert_eq!(run.2.len() as u64, run.1, "{}: per-step rewards kept", t.name);
        let last = *cumulative.last().unwrap();
        assert!((last - run.0).abs() <= 1e-9 * run.0.abs().max(1.0), "{}: trace ends at {last}, run {}", t.name, run.0);
    }

    for name in ["table-i.svg", "table-ii.svg", "table-iii.svg", "fig5-tau-sweep.svg", "fig6-traces.svg"] {
        let svg = std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{name} is not an SVG document");
        assert!(!svg.contains("NaN") && !svg.contains("inf"), "{name} has non-finite coordinates");
    }
    let bars = std::fs::read_to_string(dir.join("table-i.svg")).unwrap().matches("<rect").count();
    assert!(bars >= 2 + 9, "Table I chart has {bars} rects, expected a bar per row");

    // Every chart has its PNG copy beside the SVG, drawn from the same data with text.
    for name in ["table-i.png", "table-ii.png", "table-iii.png", "fig5-tau-sweep.png", "fig6-traces.png"] {
        let (w, h, dark) = png_ink(&dir.join(name));
        assert!(w >= 800 && h >= 600, "{name} is {w}×{h}");
        assert!(dark > 2000, "{name} has {dark} dark pixels: no text or axes drawn");
    }
}

/// The report's Zero-One rows run `zo optimize`'s strongest defaults: settings.json records
/// each row's flags, and `zo optimize` given only the required flags, or exactly those
/// recorded, reproduces the row's episode bit for bit.
#[test]
fn quick_report_rows_are_zo_optimize_with_its_defaults() {
    let Some(atla) = atla_dir_or_skip("quick_report_rows_are_zo_optimize_with_its_defaults") else {
        return;
    };
    let dir = scratch_dir("report_strongest");
    ok(&quick(&atla, &dir, &["--seeds", "1", "--taus", "20", "--protocols", "design,paper"]));
    let settings: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("settings.json")).unwrap()).unwrap();
    assert_eq!(settings["attack"], "strongest");
    assert!(settings.get("optimizer").is_none(), "a strongest record has no legacy configuration: {settings}");
    let attacks = settings["attacks"].as_object().unwrap();
    let runs = runs(&dir);
    let searched: Vec<&String> =
        runs.keys().map(|(k, _)| k).filter(|k| k.contains("zero_one") || k.contains("state")).collect();
    assert!(!searched.is_empty());
    for key in &searched {
        assert!(attacks.contains_key(key.as_str()), "settings.json has no attack for {key}");
    }
    let policy = dir.join("nominal.onnx");
    let release = atla.join("PPO/model-ppo-halfcheetah.model");
    let import =
        zo(&["import-atla", release.to_str().unwrap(), "--env", "HalfCheetah-v4", "--out", policy.to_str().unwrap()]);
    ok(&import);
    let rows = [("zero_one_obs", "obs"), ("zero_one_time", "time"), ("zero_one_combined", "obs+time")];
    for ((column, threat), protocol) in rows.iter().flat_map(|r| [(*r, "design"), (*r, "paper")]) {
        let prefix = if protocol == "paper" { "paper:" } else { "" };
        let key = format!("{prefix}HalfCheetah-v4/Nominal/{column}");
        let row: SearchRecord = serde_json::from_value(attacks[&key].clone()).expect("a typed row");
        let text = row.flags();
        let flags: Vec<&str> = text.split_whitespace().collect();
        assert!(flags.windows(2).any(|w| w == ["--threat", threat]), "{key}: {flags:?}");
        let schedule = dir.join(format!("{column}.json"));
        let base = ["optimize", "--env", "HalfCheetah-v4", "--policy", policy.to_str().unwrap(), "--seed", "1"];
        let tail = ["--steps", "40", "--budget", "4", "--out", schedule.to_str().unwrap(), "--json"];
        let recorded = [&base[..], &flags, &["--steps", "40", "--out", schedule.to_str().unwrap(), "--json"]].concat();
        let defaults = [&base[..], &["--threat", threat, "--protocol", protocol], &tail[..]].concat();
        let want = runs[&(key.clone(), 1)].0;
        for args in [recorded, defaults] {
            let got = crate::common::typed::<zo_tools::reports::OptimizeReport>(&zo(&args)).total_reward;
            assert_eq!(got.to_bits(), want.to_bits(), "{key}: zo optimize {args:?} gave {got}, the report {want}");
        }
    }
}

/// A report made with the legacy attack (as the budget-200 record) resumes as legacy
/// without being told, also from a settings file older than the `attack` field; asking it
/// for the strongest is refused.
#[test]
fn legacy_report_resumes_with_its_own_settings() {
    let Some(atla) = atla_dir_or_skip("legacy_report_resumes_with_its_own_settings") else {
        return;
    };
    let dir = scratch_dir("report_legacy");
    let extra = ["--seeds", "0", "--taus", "20"];
    ok(&quick(&atla, &dir, &[&extra[..], &["--attack", "legacy"]].concat()));
    let path = dir.join("settings.json");
    let mut settings: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(settings["attack"], "legacy");
    assert_eq!(settings["optimizer"], "sracos");
    assert!(settings.get("attacks").is_none());
    let full = std::fs::read_to_string(dir.join("runs.jsonl")).unwrap();

    // As written before the field existed, minus its last episode.
    settings.as_object_mut().unwrap().remove("attack");
    std::fs::write(&path, serde_json::to_string_pretty(&settings).unwrap()).unwrap();
    let lines: Vec<&str> = full.lines().collect();
    std::fs::write(dir.join("runs.jsonl"), lines[..lines.len() - 1].join("\n") + "\n").unwrap();
    let out = quick(&atla, &dir, &[&extra[..], &["--resume"]].concat());
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stderr).contains("1 episodes to run"));
    let last = |t: &str| t.lines().last().unwrap().split(",\"wall_s\"").next().unwrap().to_string();
    assert_eq!(last(&std::fs::read_to_string(dir.join("runs.jsonl")).unwrap()), last(&full));

    let out = quick(&atla, &dir, &[&extra[..], &["--resume", "--attack", "strongest"]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("attack was \"legacy\""), "{err}");
}

fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files.into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect()
}

#[test]
fn resumed_report_reruns_only_what_is_missing_bit_for_bit_and_bad_input_changes_nothing() {
    let Some(atla) = atla_dir_or_skip("resumed_report_reruns_only_what_is_missing") else {
        return;
    };
    let dir = scratch_dir("report_resume");
    ok(&quick(&atla, &dir, &["--threads", "1"]));
    let full = std::fs::read_to_string(dir.join("runs.jsonl")).unwrap();
    let before = snapshot(&dir);

    // Not resuming, other settings, a missing release, a bad budget: exit 2, nothing touched.
    let missing = dir.join("no-such-release");
    let cases: Vec<(Vec<&str>, &str, &Path)> = vec![
        (vec![], "--resume", &atla),
        (vec!["--resume", "--budget", "5"], "budget was 4", &atla),
        (vec!["--resume"], "no-such-release", &missing),
        (vec!["--resume", "--budget", "0"], "--budget", &atla),
        (vec!["--resume", "--seeds", "3..1"], "empty", &atla),
        (vec!["--resume", "--optimizer", "cem"], "--optimizer: only with --attack legacy", &atla),
        (vec!["--resume", "--attack", "legacy"], "attack was \"strongest\"", &atla),
    ];
    for (extra, needle, release) in cases {
        let out = quick(release, &dir, &extra);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(needle), "{extra:?}: expected «{needle}» in {err}");
        assert!(snapshot(&dir) == before, "{extra:?} changed the report");
    }

    // Drop the last three episodes: a resume reruns exactly those, on 2 threads,
    // and gets the very same bits.
    let lines: Vec<&str> = full.lines().collect();
    let kept = lines[..lines.len() - 3].join("\n") + "\n";
    std::fs::write(dir.join("runs.jsonl"), &kept).unwrap();
    let out = quick(&atla, &dir, &["--resume", "--threads", "2"]);
    ok(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("3 episodes to run"), "{err}");
    let strip = |t: &str| -> Vec<String> {
        t.lines()
            .map(|l| {
                let mut v: Value = serde_json::from_str(l).unwrap();
                // What the episode cost (its wall time, its threads) is not its result.
                v.as_object_mut().unwrap().remove("wall_s");
                v.as_object_mut().unwrap().remove("threads");
                v.to_string()
            })
            .collect()
    };
    let again = std::fs::read_to_string(dir.join("runs.jsonl")).unwrap();
    assert_eq!(strip(&again), strip(&full), "the rerun episodes differ from the first run's");

    // A finished report resumes to nothing.
    let out = quick(&atla, &dir, &["--resume"]);
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stderr).contains("0 episodes to run"));
    assert_eq!(std::fs::read_to_string(dir.join("runs.jsonl")).unwrap(), again);
}

/// `--protocols design,paper`: every table row also runs under the authors' protocol
/// (keys `paper:…`), shown beside ours in report.md, and a design-only report resumes
/// into a two-protocol one without rerunning its rows.
#[test]
fn quick_report_runs_the_paper_protocol_beside_ours() {
    let Some(atla) = atla_dir_or_skip("quick_report_runs_the_paper_protocol_beside_ours") else {
        return;
    };
    let dir = scratch_dir("report_protocols");
    let only = ["--envs", "Hopper-v4", "--taus", "20"];
    ok(&quick(&atla, &dir, &only));
    let design_runs = std::fs::read_to_string(dir.join("runs.jsonl")).unwrap();
    let out = quick(&atla, &dir, &[&only[..], &["--resume", "--protocols", "design,paper"]].concat());
    ok(&out);
    let after = std::fs::read_to_string(dir.join("runs.jsonl")).unwrap();
    assert!(after.starts_with(&design_runs), "resuming with the paper protocol changed our rows");
    let runs = runs(&dir);
    let report = paper_report(&dir);
    assert_eq!(report.protocols, ["design", "paper"]);
    let paper_rows: Vec<_> = report.rows.iter().filter(|r| r.protocol == "paper").collect();
    assert_eq!(paper_rows.len(), NETWORKS.len() * LABELS.len());
    for row in paper_rows {
        let key = row.key.as_str();
        assert!(key.starts_with("paper:Hopper-v4/"), "{key}");
        let xs: Vec<f64> = [0u64, 1].iter().map(|&s| runs[&(key.to_string(), s)].0).collect();
        assert_eq!(row.mean.unwrap().to_bits(), mean_std(&xs).0.to_bits(), "{key}");
        if key.ends_with("_jitter") {
            // The authors' jitter runs never stop at a fall.
            assert!([0u64, 1].iter().all(|&s| runs[&(key.to_string(), s)].1 == 40), "{key}");
        }
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| ours (§3) | seeds | ours (paper protocol) | seeds | paper |"), "{md}");
    assert!(md.contains("- Table") || md.contains("None among the rows"));
    for name in ["table-i-paper-protocol.svg", "table-ii-paper-protocol.svg", "table-iii-paper-protocol.svg"] {
        assert!(std::fs::read_to_string(dir.join(name)).unwrap().starts_with("<svg"), "{name}");
    }
}

/// A PNG's size and its count of dark pixels (text, axes), read with the `png` crate.
fn png_ink(path: &std::path::Path) -> (u32, u32, usize) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("one frame");
    let channels = info.color_type.samples();
    let dark = buf[..info.buffer_size()].chunks(channels).filter(|p| p.iter().take(3).all(|&v| v < 96)).count();
    (info.width, info.height, dark)
}

/// The `--quick` report as 2 shards run by GNU parallel on this machine and merged equals
/// the one-process report byte for byte (every file but the wall times in runs.jsonl);
/// shards of other settings are refused naming the field.
#[test]
fn sharded_report_merged_equals_the_one_process_report() {
    let Some(atla) = atla_dir_or_skip("sharded_report_merged_equals_the_one_process_report") else {
        return;
    };
    let Ok(parallel) = Command::new("parallel").arg("--version").output() else {
        return skip(
            "sharded_report_merged_equals_the_one_process_report",
            "GNU parallel is not installed (Debian parallel)",
        );
    };
    assert!(String::from_utf8_lossy(&parallel.stdout).contains("GNU parallel"));
    let dir = scratch_dir("report_shards");
    let one = dir.join("one");
    ok(&quick(&atla, &one, &[]));

    // The episode list: stable ids, every one in exactly one shard.
    let plan: zo_tools::reports::ReportPlan =
        crate::common::typed(&zo(&["report", "paper", "--quick", "--plan", "--json"]));
    let ids: Vec<&str> = plan.episodes.iter().map(|e| e.id.as_str()).collect();
    assert!(plan.episodes.iter().enumerate().all(|(n, e)| e.index == n && e.id.starts_with(&e.row) && e.cost > 0));
    assert_eq!(plan.total_cost, plan.episodes.iter().map(|e| e.cost).sum::<usize>());
    assert!(ids.len() > 40 && ids.iter().collect::<std::collections::HashSet<_>>().len() == ids.len());

    let zo_bin = env!("CARGO_BIN_EXE_zo");
    let shard = |i: &str| dir.join(format!("shard-{i}"));
    let template = format!(
        "{zo_bin} report paper --quick --atla {} --shard {{}}/2 --threads 1 --out {}/shard-{{}}",
        atla.display(),
        dir.display()
    );
    let run = {
        let _shared = crate::common::shared();
        Command::new("parallel").args(["--will-cite", "-j", "2", &template, ":::", "1", "2"]).output().unwrap()
    };
    assert!(run.status.success(), "parallel: {}", String::from_utf8_lossy(&run.stderr));
    let merged = dir.join("merged");
    let m = zo(&[
        "report",
        "merge",
        shard("1").to_str().unwrap(),
        shard("2").to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    ok(&m);
    let mut compared = 0;
    for entry in std::fs::read_dir(&one).unwrap() {
        let name = entry.unwrap().file_name();
        // The record and the cost sheet hold wall times; everything else follows from the results.
        if name == "runs.jsonl" || name == "COST.md" {
            continue;
        }
        let (a, b) = (std::fs::read(one.join(&name)).unwrap(), std::fs::read(merged.join(&name)).unwrap());
        assert!(a == b, "{name:?} differs between the one-process report and the merged shards");
        compared += 1;
    }
    assert!(compared >= 10, "only {compared} files compared");
    // The records hold the same episodes with the same results.
    assert_eq!(runs(&one), runs(&merged));

    // A shard made with another budget is refused, naming the field; nothing is written.
    let other = dir.join("other");
    ok(&quick(&atla, &other, &["--budget", "3", "--only", ids[0]]));
    let refused = dir.join("refused");
    let r = zo(&[
        "report",
        "merge",
        shard("1").to_str().unwrap(),
        other.to_str().unwrap(),
        "--out",
        refused.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("budget was 4, this run asks 3"), "{stderr}");
    assert!(!refused.exists());
    for bad in [vec!["--shard", "3/2"], vec!["--shard", "0/2"], vec!["--only", "no/such@0"]] {
        let r = quick(&atla, &dir.join("bad"), &bad);
        assert_eq!(r.status.code(), Some(2), "{bad:?}: {}", String::from_utf8_lossy(&r.stderr));
    }
}

/// The observation rows of Hopper choose their objective per victim and seed (`--objective
/// auto`) and their τ (20, or 300 feed-forward and 600 recurrent): settings.json records
/// `auto`, each run records its screen, and `zo optimize` with only the required flags
/// reproduces a row bit for bit with the same screen in its schedule. A record made before
/// the screen existed (those rows' runs made with the first candidate at τ = 20 and no
/// screen, the flags naming it) resumes to the same runs as a fresh report.
#[test]
fn hopper_obs_rows_screen_their_objective_and_older_records_resume_to_the_same_runs() {
    let Some(atla) = atla_dir_or_skip("hopper_obs_rows_screen_their_objective") else {
        return;
    };
    let dir = scratch_dir("report_screen");
    let only = ["--envs", "Hopper-v4", "--seeds", "0..3", "--budget", "6"];
    ok(&quick(&atla, &dir, &only));
    let settings = std::fs::read_to_string(dir.join("settings.json")).unwrap();
    let parsed: Value = serde_json::from_str(&settings).unwrap();
    let attacks = parsed["attacks"].as_object().unwrap();
    let row = |key: String| -> SearchRecord { serde_json::from_value(attacks[&key].clone()).expect("a typed row") };
    let first = "reward+failure+margin";
    for network in NETWORKS {
        let obs = row(format!("Hopper-v4/{network}/zero_one_obs"));
        assert_eq!(obs.objective, "auto", "{network}: {obs:?}");
        for column in ["zero_one_time", "zero_one_combined"] {
            let other = row(format!("Hopper-v4/{network}/{column}"));
            assert!(other.objective.starts_with(first), "{network} {column}: {other:?}");
        }
    }
    let lines: Vec<Value> = std::fs::read_to_string(dir.join("runs.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let obs: Vec<&Value> = lines.iter().filter(|r| r["key"].as_str().unwrap().ends_with("/zero_one_obs")).collect();
    assert_eq!(obs.len(), 3 * 4);
    let mut chose = [0; 2];
    for r in &obs {
        let screen = &r["screen"];
        assert_eq!(screen["budget"], 6, "{r}");
        let c = screen["candidates"].as_array().unwrap();
        // The screen tries τ = 300 too, 600 for the recurrent victim (`strongest::screen_taus`).
        let recurrent = r["key"].as_str().unwrap().contains("LSTM");
        let taus: &[Option<u64>] = if recurrent { &[Some(20), Some(600)] } else { &[Some(20), Some(300)] };
        assert_eq!(c.len(), 2 * taus.len(), "{r}");
        for (i, c) in c.iter().enumerate() {
            assert_eq!(c["tau"].as_u64(), taus[i / 2], "{r}");
            assert_eq!(c["objective"].as_str().unwrap().starts_with("reward+failure+margin"), i % 2 == 0, "{r}");
        }
        let totals: Vec<f64> = c.iter().map(|c| c["total_reward"].as_f64().unwrap()).collect();
        let won = (0..totals.len()).fold(0, |w, i| if totals[i] < totals[w] { i } else { w });
        chose[won % 2] += 1;
        // At a budget no larger than the screen's, the winner's screen episode is the run.
        assert_eq!(r["total_reward"].as_f64().unwrap().to_bits(), totals[won].to_bits(), "{r}");
    }
    eprintln!("the screen chose the first candidate {} times, the plain reward {}", chose[0], chose[1]);

    // `zo optimize` with only the required flags: the same episode and the same screen.
    let policy = dir.join("hopper-atla.onnx");
    let release = atla.join("ATLA-PPO/model-atla-ppo-hopper.model");
    ok(&zo(&["import-atla", release.to_str().unwrap(), "--env", "Hopper-v4", "--out", policy.to_str().unwrap()]));
    let schedule = dir.join("screened.json");
    for r in obs.iter().filter(|r| r["key"] == "Hopper-v4/ATLA/zero_one_obs") {
        let seed = r["seed"].as_u64().unwrap().to_string();
        let args = ["optimize", "--env", "Hopper-v4", "--policy", policy.to_str().unwrap(), "--threat", "obs"];
        let tail = ["--seed", &seed, "--steps", "40", "--budget", "6", "--out", schedule.to_str().unwrap(), "--json"];
        let v: zo_tools::reports::OptimizeReport = crate::common::typed(&zo(&[&args[..], &tail[..]].concat()));
        assert_eq!(v.total_reward.to_bits(), r["total_reward"].as_f64().unwrap().to_bits());
        assert_eq!(serde_json::to_value(v.screen).unwrap(), r["screen"], "seed {seed}");
        let written: Value = serde_json::from_str(&std::fs::read_to_string(&schedule).unwrap()).unwrap();
        assert_eq!(written["header"]["search"]["screen"], r["screen"]);
    }

    // The same record as it was before the screen, and in the form records were written in
    // then (each row's flags as text): the first candidate's episodes, no screen.
    let old = scratch_dir("report_screen_old");
    std::fs::create_dir_all(&old).unwrap();
    let mut as_flags = parsed.clone();
    for value in as_flags["attacks"].as_object_mut().unwrap().values_mut() {
        let mut row: SearchRecord = serde_json::from_value(value.clone()).unwrap();
        if row.objective == "auto" {
            row.objective = first.into();
            row.screen_taus.clear();
        }
        *value = Value::String(row.flags());
    }
    std::fs::write(old.join("settings.json"), serde_json::to_string_pretty(&as_flags).unwrap()).unwrap();
    std::fs::copy(dir.join("plan.json"), old.join("plan.json")).unwrap();
    let before: String = lines
        .iter()
        .map(|r| {
            let mut r = r.clone();
            if let Some(screen) = r.as_object_mut().unwrap().remove("screen") {
                let c = &screen["candidates"][0];
                r["total_reward"] = c["total_reward"].clone();
                r["steps"] = c["steps"].clone();
            }
            serde_json::to_string(&r).unwrap() + "\n"
        })
        .collect();
    std::fs::write(old.join("runs.jsonl"), before).unwrap();
    let out = quick(&atla, &old, &[&only[..], &["--resume"]].concat());
    ok(&out);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(said.contains("12 episodes to run"), "only the screened rows' episodes run again: {said}");
    let fresh = runs(&dir);
    let resumed = runs(&old);
    assert_eq!(fresh.len(), resumed.len());
    for (key, (total, steps, _)) in &fresh {
        let (t, s, _) = &resumed[key];
        assert_eq!((t.to_bits(), s), (total.to_bits(), steps), "{key:?}");
    }
    let now: Value = serde_json::from_str(&std::fs::read_to_string(old.join("settings.json")).unwrap()).unwrap();
    assert_eq!(now["attacks"], parsed["attacks"], "the resumed record is written typed, with the screened rows");
    // Another change of a row's attack is still refused.
    let tampered = settings.replace("\"objective\": \"auto\"", "\"objective\": \"reward\"");
    assert_ne!(tampered, settings);
    std::fs::write(old.join("settings.json"), tampered).unwrap();
    let out = quick(&atla, &old, &[&only[..], &["--resume"]].concat());
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

/// The committed budget-200 record (`docs/results/paper`, complete) regenerates its report
/// byte for byte: a change to the renderer or the verdicts shows here, not months later in
/// a stale committed file. Resumed in a copy, so the record itself is never touched.
#[test]
fn the_committed_budget_200_report_regenerates_byte_for_byte() {
    let Some(atla) = atla_dir_or_skip("the_committed_budget_200_report_regenerates_byte_for_byte") else {
        return;
    };
    let record = zo_tests::repo_root().join("docs/results/paper");
    let copy = scratch_dir("report_budget_200");
    for entry in std::fs::read_dir(&record).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, copy.join(path.file_name().unwrap())).unwrap();
    }
    let args = ["report", "paper", "--budget", "200", "--protocols", "design,paper", "--resume"];
    let out = zo(&[&args[..], &["--atla", atla.to_str().unwrap(), "--out", copy.to_str().unwrap()]].concat());
    ok(&out);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("0 episodes to run"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for entry in std::fs::read_dir(&record).unwrap() {
        let name = entry.unwrap().file_name();
        let (committed, regenerated) =
            (std::fs::read(record.join(&name)).unwrap(), std::fs::read(copy.join(&name)).unwrap());
        assert!(
            committed == regenerated,
            "{}: the regenerated file differs from the committed one",
            name.to_string_lossy()
        );
    }
}
