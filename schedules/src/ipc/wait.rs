//! How a receiver waits for a message due at a known instant ([`WaitStrategy`]): block on
//! its wake-up event, or sleep to shortly before and poll.

//! The real-time processes' messages and the iceoryx2 endpoints that carry them.
//!
//! Every message is `#[repr(C)]`, fixed-size and `Copy`: it lives in shared memory and is
//! read in place by the receiving process (zero-copy). Each service is named under a
//! session (`zo/<session>/<service>`) so concurrent runs never meet, and a run after a
//! crash starts on fresh names rather than a dead run's segments.
//!
//! One step i of the loop, with the adversary as the scheduler:
//!
//! 1. adversary → plant: [`StateRequest`] i with γ_i, sent ahead, right after observation
//!    i − 1 (the adversary, as the scheduler, decides γ_i then);
//! 2. plant → adversary: [`PlantState`] i: once action i − 1 is in, the plant integrates
//!    the hold up to t_i, then publishes the observation there at the wall instant
//!    T0 + t_i/speed (sleep, then spin), with the reward of step i − 1;
//! 3. adversary → controller: [`Observation`] i, the perturbed normalized z_i + δ_i;
//! 4. controller → plant: [`Action`] i, applied from t_i (ideal) or from its arrival
//!    (faithful).
//!
//! Every message is due at a known instant (the instants T0 + t_i/speed are known to all
//! three processes, and the chain follows at once), so a receiver can wait for it in one of
//! two ways ([`WaitStrategy`]): block on its wake-up event service, which every sender to
//! it notifies after publishing (a sleeping process's wake-up, ~130–200 µs on this project's
//! VM), or sleep until shortly before the message is due and poll the subscriber, yielding
//! between polls so that three pollers share two vCPUs, falling back to the event after a
//! bounded window (a hop of about a microsecond).

use iceoryx2::prelude::*;
use std::time::Duration;

use super::*;

/// How long before a due message the polling wait stops sleeping: the kernel's wake-up
/// latency here is tens of µs, worse under load.
pub const POLL_LEAD_NS: u64 = 100_000;

/// How a receiver waits for a message it knows is due.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Block on the wake-up event: no CPU while waiting, a process wake-up per hop.
    Event,
    /// Sleep until `lead_ns` before the message is due, then poll the subscriber (with
    /// `sched_yield` between polls) until `window_ns` after it is due, then block on the
    /// event. The window bounds the CPU a late or lost message can cost.
    Poll { lead_ns: u64, window_ns: u64 },
}

crate::named_enum! {
    /// How a process waits for a message it knows is due (`--wait`; [`WaitStrategy`] adds
    /// the polling parameters).
    "wait", pub enum WaitKind {
        Poll = "poll",
        Event = "event",
    }
}

crate::named_enum! {
    /// What runs the victim network in the controller process (`--engine`).
    "engine", pub enum EngineKind {
        /// The differentiable evaluator (f64, the offline arithmetic).
        Evaluator = "evaluator",
        /// tract, the f32 ONNX runtime.
        Tract = "tract",
    }
}

impl WaitStrategy {
    /// The default polling wait: wake 100 µs early (the kernel's wake-up latency here is
    /// tens of µs, worse under load), poll up to `window_us` past the due instant.
    pub fn poll(window_us: f64) -> WaitStrategy {
        WaitStrategy::Poll { lead_ns: POLL_LEAD_NS, window_ns: (window_us * 1e3) as u64 }
    }

    pub fn kind(self) -> WaitKind {
        match self {
            WaitStrategy::Event => WaitKind::Event,
            WaitStrategy::Poll { .. } => WaitKind::Poll,
        }
    }

    pub fn name(self) -> &'static str {
        self.kind().as_str()
    }
}

/// Waits for the next message in `inbox`, due at `due_ns` (CLOCK_MONOTONIC; 0 or a past
/// instant: due now), giving up at `give_up_ns` (`None` then). The polling path leaves the
/// wake-up notifications in place: call [`Wakeup::drain_now_and_then`] once per message,
/// after the time-critical send, so they never pile up.
pub fn recv_due<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    inbox: &Inbox<T>,
    wake: &Wakeup,
    strategy: WaitStrategy,
    due_ns: u64,
    give_up_ns: u64,
) -> Result<Option<T>, IpcError> {
    Ok(recv_due_in_place(inbox, wake, strategy, due_ns, give_up_ns)?.map(|s| *s))
}

/// [`recv_due`], the message read in place: for messages of thousands of bytes, of which
/// the receiver reads the few its lengths name.
pub fn recv_due_in_place<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    inbox: &Inbox<T>,
    wake: &Wakeup,
    strategy: WaitStrategy,
    due_ns: u64,
    give_up_ns: u64,
) -> Result<Option<Received<T>>, IpcError> {
    if let Some(v) = inbox.try_recv_in_place()? {
        return Ok(Some(v));
    }
    if let WaitStrategy::Poll { lead_ns, window_ns } = strategy {
        let wake_at = due_ns.saturating_sub(lead_ns).min(give_up_ns);
        if monotonic_ns() < wake_at {
            sleep_until_ns(wake_at);
        }
        let poll_until = due_ns.max(monotonic_ns()).saturating_add(window_ns).min(give_up_ns);
        loop {
            if let Some(v) = inbox.try_recv_in_place()? {
                return Ok(Some(v));
            }
            if monotonic_ns() >= poll_until {
                break;
            }
            // SAFETY: sched_yield has no preconditions.
            unsafe { libc::sched_yield() };
        }
    }
    loop {
        wake.drain()?;
        if let Some(v) = inbox.try_recv_in_place()? {
            return Ok(Some(v));
        }
        let now = monotonic_ns();
        if now >= give_up_ns {
            return Ok(None);
        }
        wake.wait(Duration::from_nanos((give_up_ns - now).min(50_000_000)))?;
    }
}
