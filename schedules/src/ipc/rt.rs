//! Real-time tuning of the calling thread: timer slack, CPU pinning and SCHED_FIFO, and
//! which of them took.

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

use std::time::Duration;

/// How the calling thread should be tuned for pacing.
#[derive(Debug, Clone, Copy)]
pub struct TuningRequest {
    /// Sleep until this long before each deadline, then spin.
    pub spin: Duration,
    pub timer_slack_ns: Option<u64>,
    /// Pin to this CPU.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority (1–99), if the process may use it.
    pub fifo_priority: Option<i32>,
}

impl Default for TuningRequest {
    fn default() -> Self {
        TuningRequest { spin: Duration::from_micros(100), timer_slack_ns: Some(1), cpu: None, fifo_priority: Some(50) }
    }
}

/// What [`tune_current_thread`] managed to apply.
pub use crate::summary::ThreadTuning;

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies what it can of `request` to the calling thread; refusals are reported, not fatal
/// (an unprivileged user cannot have SCHED_FIFO).
pub fn tune_current_thread(request: &TuningRequest) -> ThreadTuning {
    let mut t = ThreadTuning {
        spin_us: request.spin.as_secs_f64() * 1e6,
        timer_slack_ns: None,
        cpu: None,
        fifo_priority: None,
        refused: vec![],
    };
    if let Some(ns) = request.timer_slack_ns {
        // SAFETY: PR_SET_TIMERSLACK takes an unsigned long and touches only this thread.
        if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) } == 0 {
            t.timer_slack_ns = Some(ns);
        } else {
            t.refused.push(format!("timer slack {ns} ns: {}", os_error()));
        }
    }
    if let Some(cpu) = request.cpu {
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET stays within it for cpu < 1024.
        let ok = cpu < 1024
            && unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
            };
        if ok {
            t.cpu = Some(cpu);
        } else {
            t.refused.push(format!("affinity to CPU {cpu}: {}", os_error()));
        }
    }
    if let Some(priority) = request.fifo_priority {
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: a valid sched_param for the calling thread (pid 0).
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            t.fifo_priority = Some(priority);
        } else {
            t.refused.push(format!("SCHED_FIFO priority {priority}: {}", os_error()));
        }
    }
    t
}
