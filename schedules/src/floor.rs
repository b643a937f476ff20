//! The machine's floor for the real-time loop's design: three processes passing a token
//! round a ring with the loop's own waits (sleep to [`crate::ipc::POLL_LEAD_NS`] before the due instant, then
//! poll with `sched_yield`), paced at the loop's period, doing no work per hop. What the
//! loop measures above this is the loop's own cost; what this measures is the machine's.
//!
//! Two transports: plain shared memory (a few atomics in a `/dev/shm` file, as
//! `../shared/reference/realtime-floor/ring.c`), and iceoryx2 publish–subscribe carrying
//! the loop's own message types (the state, the observation, the action: the sizes the
//! loop moves), loaned and read in place with only the token's fields touched, and no
//! event notification. Member 0 publishes at each due instant; 1 forwards to 2, 2 back to
//! 0. Each member records the latency of the hops it receives; member 0 also the chain
//! (due instant → back at 0, three hops: what the loop's actuation error is to the plant).

use std::sync::atomic::{AtomicU64, Ordering};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::ipc::{
    Action, IpcError, Observation, POLL_LEAD_NS, PlantState, monotonic_ns, sleep_until_ns, wait_until_ns,
};

/// How long before a due instant a member stops sleeping and starts polling: the loop's.
const LEAD_NS: u64 = POLL_LEAD_NS;

crate::named_enum! {
    /// What carries the floor probe's token.
    "transport", pub enum Transport {
        /// A shared-memory file with one atomic slot per member: the machine alone.
        SharedMemory = "shm",
        /// iceoryx2 publish–subscribe with the loop's message types.
        Iceoryx2 = "iceoryx2",
    }
}

/// One ring run, as every member must know it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ring {
    pub transport: Transport,
    /// Names the shared-memory file or the iceoryx2 services (unique per run).
    pub session: String,
    pub period_ns: u64,
    pub instants: u64,
    /// CLOCK_MONOTONIC instant 0 (instant k is due at `t0_ns + k · period_ns`).
    pub t0_ns: u64,
}

/// What one member measured (ns).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MemberSamples {
    /// Per instant: sent by the previous member → seen here.
    pub hops: Vec<u64>,
    /// Member 0 only, per instant: due → the token back at member 0.
    pub chains: Vec<u64>,
}

const MEMBERS: usize = 3;

/// The shared-memory file of a ring (`/dev/shm/zo-floor-SESSION`).
pub fn shm_path(session: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("/dev/shm/zo-floor-{session}"))
}

/// Creates a ring's shared-memory file (before its members start); remove it after.
pub fn create_shm(session: &str) -> std::io::Result<()> {
    let file = std::fs::OpenOptions::new().read(true).write(true).create_new(true).open(shm_path(session))?;
    file.set_len((MEMBERS * SLOT_BYTES) as u64)
}

/// One member's slot: the instant last handed to it, and when. A cache line each.
const SLOT_BYTES: usize = 64;

struct SharedSlots {
    base: *mut u8,
    len: usize,
}

impl SharedSlots {
    fn open(session: &str) -> Result<SharedSlots, IpcError> {
        use std::os::fd::AsRawFd;
        let err = |m: String| IpcError { what: "floor shared memory".into(), message: m };
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(shm_path(session))
            .map_err(|e| err(format!("{}: {e}", shm_path(session).display())))?;
        let len = MEMBERS * SLOT_BYTES;
        // SAFETY: a shared read-write mapping of a file at least `len` bytes long.
        let base = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if base == libc::MAP_FAILED {
            return Err(err(format!("mmap: {}", std::io::Error::last_os_error())));
        }
        Ok(SharedSlots { base: base.cast(), len })
    }

    /// (instant, sent_ns) of member `m`'s slot.
    fn slot(&self, m: usize) -> (&AtomicU64, &AtomicU64) {
        // SAFETY: the mapping holds MEMBERS page-aligned, 64-byte slots of two u64s, which
        // only ever are accessed atomically, and it lives as long as `self`.
        unsafe {
            let p = self.base.add(m * SLOT_BYTES).cast::<AtomicU64>();
            (&*p, &*p.add(1))
        }
    }
}

impl Drop for SharedSlots {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `open`.
        unsafe { libc::munmap(self.base.cast(), self.len) };
    }
}

/// How long past its due instant a member waits for a token before it gives up (a member
/// that died, or a machine stalled for seconds).
const GIVE_UP_NS: u64 = 2_000_000_000;

/// The loop's wait for a token due at `due_ns`: sleep to [`LEAD_NS`] before it, then poll.
fn poll_until<T>(due_ns: u64, mut poll: impl FnMut() -> Result<Option<T>, IpcError>) -> Result<T, IpcError> {
    let wake_at = due_ns.saturating_sub(LEAD_NS);
    if monotonic_ns() < wake_at {
        sleep_until_ns(wake_at);
    }
    loop {
        if let Some(v) = poll()? {
            return Ok(v);
        }
        if monotonic_ns() > due_ns.saturating_add(GIVE_UP_NS) {
            let message = "no token 2 s past its due instant: another member stopped".into();
            return Err(IpcError { what: "floor ring".into(), message });
        }
        // SAFETY: sched_yield has no preconditions.
        unsafe { libc::sched_yield() };
    }
}

/// Runs member `member` (0, 1 or 2) of `ring` to its end.
pub fn run_member(ring: &Ring, member: usize) -> Result<MemberSamples, IpcError> {
    assert!(member < MEMBERS, "a ring has three members");
    match ring.transport {
        Transport::SharedMemory => run_shm(ring, member),
        Transport::Iceoryx2 => run_iceoryx2(ring, member),
    }
}

fn run_shm(ring: &Ring, member: usize) -> Result<MemberSamples, IpcError> {
    let slots = SharedSlots::open(&ring.session)?;
    let mut out = MemberSamples::default();
    let next = (member + 1) % MEMBERS;
    for k in 1..=ring.instants {
        let due = ring.t0_ns + k * ring.period_ns;
        let (seq, sent) = slots.slot(member);
        if member == 0 {
            // The publisher waits out the due instant itself, as the plant does.
            wait_until_ns(due, LEAD_NS);
            let (to_seq, to_sent) = slots.slot(next);
            to_sent.store(monotonic_ns(), Ordering::Relaxed);
            to_seq.store(k, Ordering::Release);
        }
        poll_until(due, || Ok((seq.load(Ordering::Acquire) >= k).then_some(())))?;
        let now = monotonic_ns();
        out.hops.push(now.saturating_sub(sent.load(Ordering::Relaxed)));
        if member == 0 {
            out.chains.push(now.saturating_sub(due));
        } else {
            let (to_seq, to_sent) = slots.slot(next);
            to_sent.store(monotonic_ns(), Ordering::Relaxed);
            to_seq.store(k, Ordering::Release);
        }
    }
    Ok(out)
}

/// A loop message the ring can carry: its instant and send time, written into a loan and
/// read from a received sample in place.
trait Token: std::fmt::Debug + ZeroCopySend + Copy + 'static {
    /// Writes the token's fields into an uninitialized loan.
    fn stamp(slot: &mut core::mem::MaybeUninit<Self>, seq: u64, sent_ns: u64);
    fn read(&self) -> (u64, u64);
}

macro_rules! token {
    ($t:ty, $sent:ident) => {
        impl Token for $t {
            fn stamp(slot: &mut core::mem::MaybeUninit<Self>, seq: u64, sent_ns: u64) {
                let p = slot.as_mut_ptr();
                // SAFETY: in-bounds field writes into the loan; the rest of the message is
                // never read (as the loop, which reads only the prefixes its lengths name).
                unsafe {
                    std::ptr::addr_of_mut!((*p).seq).write(seq);
                    std::ptr::addr_of_mut!((*p).$sent).write(sent_ns);
                }
            }
            fn read(&self) -> (u64, u64) {
                (self.seq, self.$sent)
            }
        }
    };
}
token!(PlantState, sent_ns);
token!(Observation, release_ns);
token!(Action, sent_ns);

/// The iceoryx2 side of one member: the hop into it and the hop out of it.
struct Hop<I: Token, O: Token> {
    inbox: Subscriber<ipc::Service, I, ()>,
    outbox: Publisher<ipc::Service, O, ()>,
    _node: Node<ipc::Service>,
}

fn iox_err<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError { what: format!("floor {what}"), message: format!("{e:?}") }
}

impl<I: Token, O: Token> Hop<I, O> {
    fn open(ring: &Ring, member: usize) -> Result<Hop<I, O>, IpcError> {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
        let name: NodeName =
            format!("zo-floor-{}-{member}", ring.session).as_str().try_into().map_err(iox_err("node name"))?;
        let node = NodeBuilder::new().name(&name).create::<ipc::Service>().map_err(iox_err("node"))?;
        let service = |m: usize| -> Result<ServiceName, IpcError> {
            format!("zo/floor-{}/hop{m}", ring.session).as_str().try_into().map_err(iox_err("service name"))
        };
        let into = node
            .service_builder(&service(member)?)
            .publish_subscribe::<I>()
            .open_or_create()
            .map_err(iox_err("service"))?;
        let out = node
            .service_builder(&service((member + 1) % MEMBERS)?)
            .publish_subscribe::<O>()
            .open_or_create()
            .map_err(iox_err("service"))?;
        let inbox = into.subscriber_builder().create().map_err(iox_err("subscriber"))?;
        let outbox = out.publisher_builder().create().map_err(iox_err("publisher"))?;
        // Every member is connected before the first instant, or a token could be lost.
        let since = std::time::Instant::now();
        while out.dynamic_config().number_of_subscribers() < 1 || into.dynamic_config().number_of_publishers() < 1 {
            if since.elapsed() > std::time::Duration::from_secs(10) {
                return Err(IpcError { what: "floor".into(), message: "the other members did not connect".into() });
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        Ok(Hop { inbox, outbox, _node: node })
    }

    fn send(&self, seq: u64) -> Result<(), IpcError> {
        let mut loan = self.outbox.loan_uninit().map_err(iox_err("loan"))?;
        O::stamp(loan.payload_mut(), seq, monotonic_ns());
        // SAFETY: the token's fields are written; the receiver reads nothing else.
        unsafe { loan.assume_init() }.send().map_err(iox_err("send"))?;
        Ok(())
    }

    /// The next token at or past instant `k`, read in place: its send time.
    fn receive(&self, k: u64) -> Result<Option<u64>, IpcError> {
        while let Some(sample) = self.inbox.receive().map_err(iox_err("receive"))? {
            let (seq, sent) = sample.read();
            if seq >= k {
                return Ok(Some(sent));
            }
        }
        Ok(None)
    }

    fn run(&self, ring: &Ring, member: usize) -> Result<MemberSamples, IpcError> {
        let mut out = MemberSamples::default();
        for k in 1..=ring.instants {
            let due = ring.t0_ns + k * ring.period_ns;
            if member == 0 {
                wait_until_ns(due, LEAD_NS);
                self.send(k)?;
            }
            let sent = poll_until(due, || self.receive(k))?;
            let now = monotonic_ns();
            out.hops.push(now.saturating_sub(sent));
            if member == 0 {
                out.chains.push(now.saturating_sub(due));
            } else {
                self.send(k)?;
            }
        }
        Ok(out)
    }
}

fn run_iceoryx2(ring: &Ring, member: usize) -> Result<MemberSamples, IpcError> {
    // 0 → 1 carries a state, 1 → 2 an observation, 2 → 0 an action: the loop's order.
    match member {
        0 => Hop::<Action, PlantState>::open(ring, 0)?.run(ring, 0),
        1 => Hop::<PlantState, Observation>::open(ring, 1)?.run(ring, 1),
        _ => Hop::<Observation, Action>::open(ring, 2)?.run(ring, 2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The three members as threads of one process (the bench runs them as processes): every
    /// instant's token goes round once, on both transports.
    #[test]
    fn a_token_goes_round_every_instant_on_both_transports() {
        for transport in [Transport::SharedMemory, Transport::Iceoryx2] {
            let session = format!("test{}{}", std::process::id(), transport.as_str().len());
            if transport == Transport::SharedMemory {
                create_shm(&session).unwrap();
            }
            let ring = Ring {
                transport,
                session: session.clone(),
                period_ns: 2_000_000,
                instants: 50,
                t0_ns: monotonic_ns() + 300_000_000,
            };
            let members: Vec<_> = (0..MEMBERS)
                .map(|m| {
                    let ring = ring.clone();
                    std::thread::spawn(move || run_member(&ring, m).unwrap())
                })
                .collect();
            let samples: Vec<MemberSamples> = members.into_iter().map(|h| h.join().unwrap()).collect();
            let _ = std::fs::remove_file(shm_path(&session));
            for (m, s) in samples.iter().enumerate() {
                assert_eq!(s.hops.len(), 50, "{transport}: member {m}");
                assert!(s.hops.iter().all(|&h| h < 1_000_000_000), "{transport}: member {m}: {:?}", s.hops);
            }
            assert_eq!(samples[0].chains.len(), 50);
            assert!(samples[1].chains.is_empty());
        }
    }
}
