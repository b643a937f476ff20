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
//!
//! `messages` holds the message types, `bus` the services and endpoints, `wait` the ways to
//! wait for a message, `rt` the thread tuning; the clock they share is [`crate::clock`].

mod bus;
mod messages;
mod rt;
mod wait;

pub use bus::*;
pub use messages::*;
pub use rt::*;
pub use wait::*;

/// Where the replay modes are defined: a schedule's robust search records one, IPC or not.
pub use crate::clock::{monotonic_ns, process_cpu_ns, sleep_until_ns, thread_cpu_ns, wait_until_ns};
pub use crate::schedule::ReplayMode;
pub(crate) use bus::channel;
