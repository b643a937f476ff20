//! The iceoryx2 side: the loop's participants and streams ([`Topic`], [`Channel`]), a run's
//! [`Bus`] of services under its session, and the endpoints ([`Outbox`], [`Inbox`],
//! [`Wakeup`]) each process holds.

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

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::time::Duration;

use super::*;

/// The run's participants (the three processes and the recorder); each has one inbox
/// (wake-up event) named after it. (A bundle's `Role`, victim or adversary, is another thing.)
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Participant {
    Plant,
    Controller,
    Adversary,
    /// `zo replay --mcap`: listens to every service, sends nothing.
    Recorder,
}

impl Participant {
    pub fn name(self) -> &'static str {
        match self {
            Participant::Plant => "plant",
            Participant::Controller => "controller",
            Participant::Adversary => "adversary",
            Participant::Recorder => "recorder",
        }
    }
}

crate::named_enum! {
    /// Every stream of the real-time loop, named once: the name is the MCAP topic a
    /// recording writes it under and, below the session, the iceoryx2 service that carries
    /// it (`zo/<session>/adversary/request`, …). [`Channel`] ties each carried one to its
    /// payload type.
    "topic", pub enum Topic {
        /// The adversary asks the plant for the state at the next instant ([`StateRequest`]).
        Request = "/adversary/request",
        /// The plant's state at an instant ([`PlantState`]).
        PlantState = "/plant/state",
        /// The (perturbed) observation released to the controller ([`Observation`]).
        Observation = "/adversary/observation",
        /// The controller's action ([`Action`]).
        Action = "/controller/action",
        /// Body poses for the recorder ([`PlantPoses`]), recorded as Foxglove frame transforms.
        Transforms = "/plant/transforms",
        /// Planned against actual actuation instants: derived by the recorder, not carried.
        Timing = "/timing",
        /// The controller's hello to the plant ([`crate::contract::ControllerHello`]), once
        /// at connect: carried, not recorded.
        Hello = "/controller/hello",
    }
}

/// A stream the processes exchange: its topic and the message type it carries.
pub trait Channel {
    const TOPIC: Topic;
    type Payload: std::fmt::Debug + ZeroCopySend + Copy + 'static;
}

macro_rules! channel {
    ($(#[$meta:meta])* $name:ident: $topic:ident => $payload:ty) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy)]
        pub enum $name {}
        impl $crate::ipc::Channel for $name {
            const TOPIC: $crate::ipc::Topic = $crate::ipc::Topic::$topic;
            type Payload = $payload;
        }
    };
}

pub(crate) use channel;

channel!(
    /// The adversary's requests to the plant.
    Requests: Request => StateRequest
);

channel!(
    /// The plant's states, to the adversary.
    States: PlantState => PlantState
);

channel!(
    /// The observations the adversary releases to the controller.
    Observations: Observation => Observation
);

channel!(
    /// The controller's actions, to the plant.
    Actions: Action => Action
);

channel!(
    /// The plant's body poses, to the recorder.
    Poses: Transforms => PlantPoses
);

/// The iceoryx2 service of `service` (a topic, or a wake-up event) under a session.
pub fn service_name(session: &str, service: &str) -> String {
    format!("zo/{session}/{}", service.trim_start_matches('/'))
}

#[derive(Debug, thiserror::Error)]
#[error("iceoryx2 {what}: {message}")]
pub struct IpcError {
    pub what: String,
    pub message: String,
}

fn ipc_err(what: impl Into<String>) -> impl FnOnce(&dyn std::fmt::Debug) -> IpcError {
    let what = what.into();
    move |e| IpcError { what, message: format!("{e:?}") }
}

/// Every publish-subscribe service's `subscriber_max_buffer_size`, and every subscriber's
/// buffer: deep enough that a subscriber never loses a message of a run. Every participant
/// must open the services with it (schedules/IPC.md).
pub const SUBSCRIBER_BUFFER: usize = 4096;

/// A process's attachment to a session.
pub struct Bus {
    node: Node<ipc::Service>,
    session: String,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus").field("session", &self.session).finish()
    }
}

/// Sends `T` to one role and wakes it.
pub struct Outbox<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> std::fmt::Debug for Outbox<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Outbox")
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> std::fmt::Debug for Inbox<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Inbox")
    }
}

impl std::fmt::Debug for Wakeup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Wakeup")
    }
}

/// Receives `T`, sleeping on this process's wake-up event in between.
pub struct Inbox<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
}

/// This process's wake-up event.
pub struct Wakeup {
    listener: Listener<ipc::Service>,
    /// Messages taken since the last drain ([`Wakeup::drain_now_and_then`]).
    undrained: std::cell::Cell<u32>,
}

/// Messages a polling receiver takes between drains of its wake-up event. A notifier makes
/// its system call only when the listener was drained since its last notification, so
/// draining every message cost three `sendto` and three `recvfrom` per instant. Never
/// draining blocked the senders after ~1000 steps when the drain was added (an earlier
/// iceoryx2); draining every 32nd message keeps a drain in every run of messages.
pub const DRAIN_EVERY: u32 = 32;

impl Bus {
    pub fn join(session: &str, role: Participant) -> Result<Bus, IpcError> {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
        let name: NodeName =
            format!("zo-{session}-{}", role.name()).as_str().try_into().map_err(|e| ipc_err("node name")(&e))?;
        let node = NodeBuilder::new().name(&name).create::<ipc::Service>().map_err(|e| ipc_err("node")(&e))?;
        Ok(Bus { node, session: session.to_string() })
    }

    pub fn session(&self) -> &str {
        &self.session
    }

    fn pubsub<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        service: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>, IpcError> {
        let name = service_name(&self.session, service);
        let sname: ServiceName = name.as_str().try_into().map_err(|e| ipc_err(format!("service name {name}"))(&e))?;
        self.node
            .service_builder(&sname)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .open_or_create()
            .map_err(|e| ipc_err(format!("service {name}"))(&e))
    }

    fn event(
        &self,
        role: Participant,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        let name = service_name(&self.session, &format!("{}/wake", role.name()));
        let sname: ServiceName = name.as_str().try_into().map_err(|e| ipc_err(format!("service name {name}"))(&e))?;
        self.node.service_builder(&sname).event().open_or_create().map_err(|e| ipc_err(format!("event {name}"))(&e))
    }

    /// An outbox for channel `C`'s messages, read by `to`.
    pub fn outbox<C: Channel>(&self, to: Participant) -> Result<Outbox<C::Payload>, IpcError> {
        let service = C::TOPIC.as_str();
        let factory = self.pubsub::<C::Payload>(service)?;
        let publisher = factory.publisher_builder().create().map_err(|e| ipc_err(service)(&e))?;
        let notifier = self.event(to)?.notifier_builder().create().map_err(|e| ipc_err(service)(&e))?;
        Ok(Outbox { service: factory, publisher, notifier })
    }

    /// An inbox for channel `C`'s messages.
    pub fn inbox<C: Channel>(&self) -> Result<Inbox<C::Payload>, IpcError> {
        let service = C::TOPIC.as_str();
        let factory = self.pubsub::<C::Payload>(service)?;
        let subscriber =
            factory.subscriber_builder().buffer_size(SUBSCRIBER_BUFFER).create().map_err(|e| ipc_err(service)(&e))?;
        Ok(Inbox { service: factory, subscriber })
    }

    pub fn wakeup(&self, me: Participant) -> Result<Wakeup, IpcError> {
        let listener = self.event(me)?.listener_builder().create().map_err(|e| ipc_err("wake-up listener")(&e))?;
        Ok(Wakeup { listener, undrained: std::cell::Cell::new(0) })
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    /// How many subscribers are connected (the reader has started when this is ≥ 1).
    pub fn readers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    pub fn send(&self, value: T) -> Result<(), IpcError> {
        self.loan(value)?.send()
    }

    /// `value` written into shared memory now, sent later by [`Loan::send`]: a sender whose
    /// message is due at an instant writes it (thousands of bytes) before the wait, and only
    /// stamps the send time after it, so the copy is not part of the hop.
    pub fn loan(&self, value: T) -> Result<Loan<'_, T>, IpcError> {
        let sample = self.publisher.loan_uninit().map_err(|e| ipc_err("loan")(&e))?;
        Ok(Loan { sample: sample.write_payload(value), notifier: &self.notifier })
    }
}

/// A message in shared memory, not yet sent: change it in place, then [`Loan::send`].
pub struct Loan<'a, T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    sample: iceoryx2::sample_mut::SampleMut<ipc::Service, T, ()>,
    notifier: &'a Notifier<ipc::Service>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> std::fmt::Debug for Loan<'_, T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Loan")
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> std::ops::Deref for Loan<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> std::ops::DerefMut for Loan<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        self.sample.payload_mut()
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Loan<'_, T> {
    /// Publishes the message, then wakes its receiver if it sleeps on its event.
    pub fn send(self) -> Result<(), IpcError> {
        self.sample.send().map_err(|e| ipc_err("send")(&e))?;
        self.notifier.notify().map_err(|e| ipc_err("notify")(&e))?;
        Ok(())
    }
}

/// A received message read in place in shared memory (no copy of its full capacity): it
/// holds its slot until dropped.
pub type Received<T> = iceoryx2::sample::Sample<ipc::Service, T, ()>;

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    /// How many publishers the service has (the sender has started when this is ≥ 1).
    pub fn writers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Connects to every publisher the service has now. A publisher's messages reach only
    /// the subscribers connected to it before it closes: one that exits between two
    /// receives of a subscriber that never connected to it (a short lockstep run, a stalled
    /// recorder) loses them all. Once connected they are kept until read. (Every receive
    /// connects too.)
    pub fn connect(&self) -> Result<(), IpcError> {
        self.subscriber.update_connections().map_err(|e| ipc_err("connect")(&e))
    }

    /// The next message, if one is waiting (copied out).
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        Ok(self.try_recv_in_place()?.map(|s| *s))
    }

    /// The next message, if one is waiting, read in place.
    pub fn try_recv_in_place(&self) -> Result<Option<Received<T>>, IpcError> {
        self.subscriber.receive().map_err(|e| ipc_err("receive")(&e))
    }
}

impl Wakeup {
    /// Consumes notifications already delivered, without blocking. Every receive loop calls
    /// it: notifications for messages taken without sleeping would otherwise pile up until
    /// the senders' notify blocks (after about a thousand steps).
    pub fn drain(&self) -> Result<(), IpcError> {
        self.undrained.set(0);
        self.listener.try_wait(|_| {}).map_err(|e| ipc_err("drain")(&e))?;
        Ok(())
    }

    /// [`Wakeup::drain`] every [`DRAIN_EVERY`]th call: what a receive loop calls once per
    /// message, after its time-critical send.
    pub fn drain_now_and_then(&self) -> Result<(), IpcError> {
        let n = self.undrained.get() + 1;
        if n >= DRAIN_EVERY {
            return self.drain();
        }
        self.undrained.set(n);
        Ok(())
    }

    /// Sleeps until some sender notifies this process or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<(), IpcError> {
        self.listener.timed_wait(|_| {}, timeout).map_err(|e| ipc_err("wait")(&e))?;
        Ok(())
    }
}

#[cfg(test)]
mod delivery_tests {
    use super::*;

    fn request(seq: u64) -> StateRequest {
        // SAFETY: all-zero bytes are a valid value of this integer/float struct.
        StateRequest { seq, ..unsafe { std::mem::zeroed() } }
    }

    fn received(inbox: &Inbox<StateRequest>) -> Vec<u64> {
        std::iter::from_fn(|| inbox.try_recv().unwrap()).map(|r| r.seq).collect()
    }

    /// What the recorder's order of opening rests on (recorder.rs, `Inboxes`): a publisher
    /// that sends and closes before a subscriber's first receive reaches it only if the
    /// subscriber connected while the publisher was open.
    #[test]
    fn messages_of_a_closed_publisher_reach_only_the_inboxes_connected_to_it() {
        let session = format!("delivery-{}", std::process::id());
        let reader = Bus::join(&session, Participant::Recorder).unwrap();
        let (connected, unconnected) = (reader.inbox::<Requests>().unwrap(), reader.inbox::<Requests>().unwrap());
        {
            let writer = Bus::join(&session, Participant::Adversary).unwrap();
            let outbox = writer.outbox::<Requests>(Participant::Plant).unwrap();
            assert_eq!((connected.writers(), outbox.readers()), (1, 2));
            connected.connect().unwrap();
            for seq in 0..3 {
                outbox.send(request(seq)).unwrap();
            }
        }
        assert_eq!(connected.writers(), 0, "the publisher closed");
        assert_eq!(received(&connected), [0, 1, 2]);
        assert_eq!(received(&unconnected), Vec::<u64>::new(), "iceoryx2 now delivers to late subscribers");
    }
}
