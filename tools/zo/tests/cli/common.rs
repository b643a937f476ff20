//! What the tests of `zo` share: running the binary, and keeping real-time runs alone.
//!
//! libtest runs the tests of one binary on as many threads as there are cores. Searches and
//! reports beside a real-time loop would show up in its deadlines and in what a timing test
//! measures, so a test that runs the loop (or measures time) holds [`alone`] for its whole
//! length, and every other test's `zo` process waits for it: [`zo`] takes the shared side
//! of the same lock for each process it runs.

use std::cell::Cell;
use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

static LOOP: RwLock<()> = RwLock::new(());

thread_local! {
    // Set while this test thread holds [`alone`], so its own `zo` calls do not wait on it.
    static ALONE: Cell<bool> = const { Cell::new(false) };
}

/// The `zo` binary cargo built for these tests.
pub fn zo_path() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_zo"))
}

/// Runs `zo ARGS` to completion, after any real-time test in progress.
pub fn zo(args: &[&str]) -> Output {
    let run = || Command::new(zo_path()).args(args).output().expect("run zo");
    if ALONE.get() {
        run()
    } else {
        let _shared = LOOP.read().unwrap_or_else(|e| e.into_inner());
        run()
    }
}

/// The shared side of the lock, for a test that starts `zo` processes some other way (GNU
/// parallel's shards): no real-time test runs while it is held.
pub fn shared() -> RwLockReadGuard<'static, ()> {
    LOOP.read().unwrap_or_else(|e| e.into_inner())
}

/// Exclusive use of the machine for one test: no other test's `zo` runs until it drops.
#[must_use]
#[derive(Debug)]
pub struct Alone {
    _guard: RwLockWriteGuard<'static, ()>,
}

impl Drop for Alone {
    fn drop(&mut self) {
        ALONE.set(false);
    }
}

/// Waits until no other test runs `zo`, then keeps it so until the guard drops.
pub fn alone() -> Alone {
    let guard = LOOP.write().unwrap_or_else(|e| e.into_inner());
    ALONE.set(true);
    Alone { _guard: guard }
}

/// [`alone`], after checking the three loop processes were built beside `zo`.
pub fn require_process_binaries() -> Alone {
    for name in ["plant_sim", "controller", "adversary"] {
        let p = zo_path().with_file_name(name);
        assert!(
            p.is_file(),
            "{} is missing: run the workspace's tests (cargo test --workspace) so it is built",
            p.display()
        );
    }
    alone()
}

/// A command's `--json` output read into its typed report (`zo_tools::reports`): every field
/// checked, and written back to the very bytes the command printed (in the report's own key
/// order, or sorted for the reports printed through `zo_tools::reports::sorted`).
pub fn typed<T: serde::de::DeserializeOwned + serde::Serialize>(out: &Output) -> T {
    assert!(out.status.success(), "zo failed: {}", String::from_utf8_lossy(&out.stderr));
    typed_text(&String::from_utf8_lossy(&out.stdout))
}

/// [`typed`] for JSON text, e.g. a file a command wrote.
pub fn typed_text<T: serde::de::DeserializeOwned + serde::Serialize>(text: &str) -> T {
    let report: T = serde_json::from_str(text).unwrap_or_else(|e| panic!("not a {}: {e}", std::any::type_name::<T>()));
    let (own, sorted) = (serde_json::to_string(&report).unwrap(), zo_tools::reports::sorted(&report));
    let text = text.trim_end();
    assert!(
        own == text || sorted.to_string() == text || serde_json::to_string_pretty(&sorted).unwrap() == text,
        "{} does not write back to the bytes printed",
        std::any::type_name::<T>()
    );
    report
}
