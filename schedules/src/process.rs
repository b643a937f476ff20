//! What the programs share (`zo` and the three real-time processes): how they fail, the
//! exit code each failure maps to (2 for bad input, nothing started; 1 at run time), and
//! the flags of a real-time thread. For binaries only (the `process` feature): libraries
//! return their own `thiserror` errors, which a program classifies here (docs/design.md §8).

use std::fmt::Display;

use crate::ipc::{WaitKind, WaitStrategy};

/// A program's failure, sorted by whose fault it is.
#[derive(Debug)]
pub enum Failure {
    /// The user's data or arguments are wrong; nothing was run or written (exit 2).
    BadInput(anyhow::Error),
    /// The input was fine but the work failed: missing set-up, I/O, the simulator, a peer
    /// process (exit 1).
    Runtime(anyhow::Error),
}

/// `?` on any other error is a run-time failure; bad input is always said explicitly
/// ([`Classify::bad_input`], [`Failure::bad`]), because exit 2 promises nothing started.
impl<E: Into<anyhow::Error>> From<E> for Failure {
    fn from(e: E) -> Failure {
        Failure::Runtime(e.into())
    }
}

impl Failure {
    /// Bad input from a plain message.
    pub fn bad(message: impl Display) -> Failure {
        Failure::BadInput(anyhow::anyhow!("{message}"))
    }

    /// The error with its cause chain.
    pub fn error(&self) -> &anyhow::Error {
        match self {
            Failure::BadInput(e) | Failure::Runtime(e) => e,
        }
    }

    /// 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> std::process::ExitCode {
        std::process::ExitCode::from(match self {
            Failure::BadInput(_) => 2,
            Failure::Runtime(_) => 1,
        })
    }
}

/// The error and its causes on one line, `outer: inner: …`, as a program prints it.
impl Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.error())
    }
}

/// The result of a command or of a process's run.
pub type CmdResult<T = ()> = Result<T, Failure>;

/// `.bad_input(context)` / `.runtime(context)` on any error, adding a context line.
pub trait Classify<T> {
    fn bad_input(self, context: impl Display) -> CmdResult<T>;
    fn runtime(self, context: impl Display) -> CmdResult<T>;
}

impl<T, E: Into<anyhow::Error>> Classify<T> for Result<T, E> {
    fn bad_input(self, context: impl Display) -> CmdResult<T> {
        self.map_err(|e| Failure::BadInput(e.into().context(context.to_string())))
    }
    fn runtime(self, context: impl Display) -> CmdResult<T> {
        self.map_err(|e| Failure::Runtime(e.into().context(context.to_string())))
    }
}

/// `Err(Failure::bad(message))`.
pub fn bad_input<T>(message: impl Display) -> CmdResult<T> {
    Err(Failure::bad(message))
}

/// Asks the kernel to end this process when its parent dies: `zo` supervises the three
/// processes, and if it is killed outright (SIGKILL, no chance to stop them) they must not
/// run on. A process whose parent is already gone gets an error to stop on.
pub fn die_with_parent() -> CmdResult {
    let parent = std::os::unix::process::parent_id();
    // SAFETY: PR_SET_PDEATHSIG takes a signal number and affects only this process.
    unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) };
    // The parent may have died before the call took effect.
    if std::os::unix::process::parent_id() != parent {
        return Err(Failure::Runtime(anyhow::anyhow!("the supervising process (pid {parent}) is gone")));
    }
    Ok(())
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
