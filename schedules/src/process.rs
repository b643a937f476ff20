//! What the three real-time processes share as programs: how they fail and exit (2 for bad
//! input, 1 at run time, as every `zo` command), and the flags of their real-time thread.

use crate::ipc::{WaitKind, WaitStrategy};

/// A process's failure: bad input (exit 2, nothing started) or at run time (exit 1).
#[derive(Debug)]
pub enum Failure {
    BadInput(anyhow::Error),
    Runtime(anyhow::Error),
}

impl<E: Into<anyhow::Error>> From<E> for Failure {
    fn from(e: E) -> Failure {
        Failure::Runtime(e.into())
    }
}

/// Asks the kernel to end this process when its parent dies: `zo` supervises the three
/// processes, and if it is killed outright (SIGKILL, no chance to stop them) they must not
/// run on. A process whose parent is already gone exits at once.
pub fn die_with_parent() {
    let parent = std::os::unix::process::parent_id();
    // SAFETY: PR_SET_PDEATHSIG takes a signal number and affects only this process.
    unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) };
    // The parent may have died before the call took effect.
    if std::os::unix::process::parent_id() != parent {
        std::process::exit(1);
    }
}

/// Prints a failure as `NAME: error: …` with its cause chain and maps it to the exit code.
pub fn exit(name: &str, result: Result<(), Failure>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(Failure::BadInput(e)) => {
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::from(2)
        }
        Err(Failure::Runtime(e)) => {
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

/// How a process's real-time thread waits and where it runs (`zo replay` passes its own
/// `--wait`, `--poll-window-us` and `--pin` on).
#[derive(Debug, Clone, clap::Args)]
pub struct LoopArgs {
    /// poll (sleep until just before a message is due, then poll) or event (block on the
    /// wake-up event).
    #[arg(long, default_value_t = WaitKind::Poll)]
    pub wait: WaitKind,
    /// How long past its due instant a message is polled for before blocking on the event.
    #[arg(long, default_value_t = 200.0)]
    pub poll_window_us: f64,
    /// Pin the real-time thread to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
}

impl LoopArgs {
    /// The wait these flags name.
    pub fn wait_strategy(&self) -> WaitStrategy {
        match self.wait {
            WaitKind::Event => WaitStrategy::Event,
            WaitKind::Poll => WaitStrategy::poll(self.poll_window_us),
        }
    }
}
