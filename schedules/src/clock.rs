//! The one clock of the real-time loop: CLOCK_MONOTONIC, every timestamp in the messages,
//! read in ns; the CPU-time clocks; and the one way to wait for an instant — an absolute
//! sleep to a margin before it, then a poll of the clock (the kernel's wake-up latency is
//! paid inside the margin, the last microseconds are exact). [`Clock`] is where code that
//! plans against deadlines reads the time, so a test can give it its own.

/// Nanoseconds on CLOCK_MONOTONIC, the clock every timestamp in the messages uses (the
/// one `std::time::Instant` reads on Linux), comparable across processes.
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CPU time this process has used (all threads), ns.
pub fn process_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_PROCESS_CPUTIME_ID)
}

/// CPU time the calling thread has used, ns.
pub fn thread_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_THREAD_CPUTIME_ID)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid timespec to write into; the clock ids are the kernel's constants.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reads `deadline_ns` (at once if it has passed).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a valid absolute timespec; EINTR just ends the sleep early (the poll covers it).
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
}

/// How the last stretch before an instant is polled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// Yield between reads: the loop's three processes wait near the same instants on two
    /// vCPUs, and under SCHED_FIFO a spinner that never yields keeps a same-priority poller
    /// off its CPU.
    Yield,
    /// A bare spin (the CPU's pause hint between reads): the wait-strategy study's spin.
    Spin,
}

/// Waits until CLOCK_MONOTONIC reads `deadline_ns`: an absolute sleep to `spin_ns` before it
/// (none when less is left; `u64::MAX`: never sleep), then `poll`. Returns how late it
/// returned (ns).
pub fn wait_until(deadline_ns: u64, spin_ns: u64, poll: Poll) -> u64 {
    if monotonic_ns().saturating_add(spin_ns) < deadline_ns {
        sleep_until_ns(deadline_ns - spin_ns);
    }
    loop {
        let now = monotonic_ns();
        if now >= deadline_ns {
            return now - deadline_ns;
        }
        match poll {
            // SAFETY: sched_yield has no preconditions.
            Poll::Yield => unsafe {
                libc::sched_yield();
            },
            Poll::Spin => std::hint::spin_loop(),
        }
    }
}

/// [`wait_until`] polling with yields: how the loop's processes wait for their instants.
pub fn wait_until_ns(deadline_ns: u64, spin_ns: u64) -> u64 {
    wait_until(deadline_ns, spin_ns, Poll::Yield)
}

/// Where code that plans against deadlines reads the time (ns): [`Monotonic`] in a run,
/// the deadlines' own clock; a test's clock in tests.
pub trait Clock: Send {
    fn now_ns(&self) -> u64;
}

/// CLOCK_MONOTONIC, the clock the real-time loop's deadlines are on.
#[derive(Debug, Default, Clone, Copy)]
pub struct Monotonic;

impl Clock for Monotonic {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_returns_at_or_after_its_instant_either_way_it_polls() {
        for poll in [Poll::Yield, Poll::Spin] {
            for spin_ns in [0, 200_000, u64::MAX] {
                let deadline = monotonic_ns() + 2_000_000;
                let late = wait_until(deadline, spin_ns, poll);
                let now = monotonic_ns();
                assert!(now >= deadline && now - deadline >= late, "{poll:?} spin {spin_ns}: returned early");
            }
            // A passed instant returns at once.
            assert!(wait_until(monotonic_ns().saturating_sub(1_000_000), 100_000, poll) >= 1_000_000);
        }
    }

    #[test]
    fn the_clocks_move_forward() {
        let (t, c) = (monotonic_ns(), thread_cpu_ns());
        let mut x = 0u64;
        for k in 0..200_000u64 {
            x = x.wrapping_mul(31).wrapping_add(k);
        }
        std::hint::black_box(x);
        assert!(monotonic_ns() > t && thread_cpu_ns() > c && process_cpu_ns() >= thread_cpu_ns() - c);
    }
}
