//! Helpers for the workspace-level tests: where the Python reference implementations
//! live and how a test decides between running, skipping and failing without them.
//!
//! References (gymnasium, zoopt, pycma, the official mcap reader) sit in the venv that
//! `bash tools/scripts/setup.sh --venv` builds; the ATLA release and SafeRL's source in `../shared`.
//! Without one a test goes through [`skip`]: counted as skipped locally, a failure under CI,
//! because CI must compare.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// The repository root (this crate is `tests/` inside it).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// The reference venv's interpreter, if it was built.
pub fn reference_python() -> Option<PathBuf> {
    let python = PathBuf::from(env!("ZO_DEPS_DIR")).join("venv").join("bin").join("python");
    python.is_file().then_some(python)
}

/// A test that cannot run without a reference nobody here wrote (the venv, the ATLA
/// release, SafeRL's source, stress-ng, cyclictest, GNU parallel) calls this instead of
/// returning quietly. Under CI (`CI` set to anything but `false`/`0`) every reference
/// must be present, so it panics; elsewhere it prints the reason and appends one line to
/// the skip log, which `tools/scripts/test.sh` counts into its closing line (libtest itself would
/// count the test as passed). `test` starts with the test function's name (a parenthesis
/// may say which part skipped): a test counts once however many of its parts skip.
///
/// The log is `$ZO_SKIP_LOG` when set, else `target/test-skips.log`.
pub fn skip(test: &str, reason: &str) {
    if under_ci() {
        panic!("{test}: {reason}; under CI every reference must be present");
    }
    eprintln!("SKIP {test}: {reason}");
    let log = std::env::var_os("ZO_SKIP_LOG")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("target").join("test-skips.log"));
    // One write of the whole line per skip (O_APPEND): concurrent tests interleave whole lines.
    use std::io::Write;
    if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(&log) {
        let _ = f.write_all(format!("{test}: {reason}\n").as_bytes());
    }
}

/// Whether this run is CI's, where a missing reference is a failure.
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !matches!(v.as_str(), "" | "0" | "false"))
}

/// `found`, or `None` after [`skip`] recorded why the calling test cannot run.
pub fn require<T>(test: &str, found: Option<T>, reason: &str) -> Option<T> {
    if found.is_none() {
        skip(test, reason);
    }
    found
}

/// Whether `program` is on the PATH.
pub fn installed(program: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {program}")]).output().is_ok_and(|o| o.status.success())
}

/// The reference venv's interpreter, or `None` after [`skip`].
pub fn reference_python_or_skip(test: &str) -> Option<PathBuf> {
    require(test, reference_python(), "no reference venv (run `bash tools/scripts/setup.sh --venv`)")
}

/// Runs a Python reference from `tests/references/` with the reference interpreter; panics with its
/// stderr on failure.
pub fn run_reference(python: &Path, script: &str, args: &[&Path]) {
    let out = Command::new(python)
        .arg(repo_root().join("tests").join("references").join(script))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", python.display()));
    assert!(out.status.success(), "{script} failed:\n{}", String::from_utf8_lossy(&out.stderr));
}

/// A fresh scratch folder under the target dir, removed and re-made per call.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = repo_root().join("target").join("test-scratch").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Runs `tests/references/gym_reference.py` on `cases` (see its docstring) in scratch folder `name`
/// and returns its per-case results, after checking it ran gymnasium 1.4.0.
pub fn gym_reference(python: &Path, name: &str, cases: &Value) -> Vec<Value> {
    let dir = scratch_dir(name);
    let (cases_path, out_path) = (dir.join("cases.json"), dir.join("reference.json"));
    std::fs::write(&cases_path, serde_json::to_vec(cases).expect("cases serialize")).expect("write cases");
    run_reference(python, "gym_reference.py", &[&cases_path, &out_path]);
    let reference: Value = serde_json::from_slice(&std::fs::read(&out_path).expect("read reference output"))
        .expect("reference output is JSON");
    assert_eq!(reference["gymnasium"], "1.4.0", "the reference venv has another gymnasium");
    reference["results"].as_array().expect("results array").clone()
}

/// A JSON array of numbers as floats (panics on anything else: test data only).
pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

/// The ATLA release (`$ZO_ATLA_DIR`, else `../shared/atla` beside the repository), or
/// `None` after [`skip`].
pub fn atla_dir_or_skip(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("ZO_ATLA_DIR").map(PathBuf::from).unwrap_or_else(|| repo_root().join("../shared/atla"));
    let reason = format!("no ATLA release at {} (set ZO_ATLA_DIR)", dir.display());
    require(test, dir.is_dir().then_some(dir), &reason)
}

/// SafeRL's source (`$SAFERL_ROOT`, else `../shared/reference/saferl` beside the
/// repository), or `None` after printing why the calling test skips.
pub fn saferl_dir_or_skip(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("SAFERL_ROOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/reference/saferl"));
    let reason = format!("no SafeRL source at {} (set SAFERL_ROOT)", dir.display());
    require(test, dir.join("configs/rejoin/rejoin_default.yaml").is_file().then_some(dir), &reason)
}
