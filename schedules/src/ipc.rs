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

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

/// The widest observation (Humanoid-v4: 376) and action (Humanoid-v4: 17) a message can
/// carry, and the most bodies a pose message can (Humanoid-v4: 14; a robot from a spec file
/// may have more).
pub const MAX_OBS: usize = 384;
pub const MAX_ACT: usize = 32;
pub const MAX_BODIES: usize = 64;
/// The widest simulator snapshot a [`PlantState`] carries for the online planner (a spec
/// plant's snapshot holds its MuJoCo integration state and its cached observation:
/// Humanoid-v4's ~590 values).
pub const MAX_SNAPSHOT: usize = 1024;

/// Adversary → plant: integrate up to instant `seq` (offset `gamma` s) and publish the state
/// there at `planned_ns`, or stop.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("zo::StateRequest")]
pub struct StateRequest {
    pub seq: u64,
    pub gamma: f64,
    /// Wall-clock origin T0 of the run (CLOCK_MONOTONIC ns): sim time t ↔ T0 + t/speed.
    pub t0_ns: u64,
    /// The wall instant of t_seq (0 in lockstep: publish at once).
    pub planned_ns: u64,
    pub sent_ns: u64,
    /// 1: the run is over, exit.
    pub stop: u8,
}

/// Plant → recorder: every body's world pose at instant `seq` (for Foxglove's 3D panel).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("zo::PlantPoses")]
pub struct PlantPoses {
    pub seq: u64,
    pub t_sim: f64,
    pub bodies: u32,
    /// x, y, z per body.
    pub pos: [f64; 3 * MAX_BODIES],
    /// w, x, y, z (MuJoCo's order) per body.
    pub quat: [f64; 4 * MAX_BODIES],
}

/// Plant → adversary: the state at instant `seq`.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("zo::PlantState")]
pub struct PlantState {
    pub seq: u64,
    /// Simulated time at which the observation was taken.
    pub t_sim: f64,
    /// Reward of step seq − 1 (0 for the first state).
    pub reward: f64,
    /// Step seq − 1 ended the episode.
    pub terminated: u8,
    /// Step seq − 1 had no action in time and held the one before (deadline miss).
    pub missed: u8,
    pub obs_len: u32,
    pub obs: [f64; MAX_OBS],
    pub sent_ns: u64,
    /// How late after its planned wall instant the state went out (ns).
    pub lateness_ns: u64,
    /// For action seq − 1: observation release → action arrival at the plant (ns), and
    /// arrival − its planned wall instant T0 + t_{seq−1}/speed (ns, 0 if early); both
    /// `u64::MAX` when it never arrived.
    pub hop_ns: u64,
    pub actuation_error_ns: u64,
    /// The single hops behind it (ns, `u64::MAX` when not measured): request `seq` sent →
    /// at the plant (ahead of time, off the critical path); observation `seq − 1` released →
    /// at the controller; action `seq − 1` sent → at the plant.
    pub request_hop_ns: u64,
    pub observation_hop_ns: u64,
    pub action_hop_ns: u64,
    /// The controller's compute for the latest action that reached the plant during step
    /// seq − 1 (action seq − 1, or an earlier one arriving late): from the observation's
    /// arrival there to the action's send (ns; `u64::MAX`: none arrived, or the controller
    /// did not measure its observation hop).
    pub controller_compute_ns: u64,
    /// CPU time the plant and the controller processes have used so far (ns).
    pub plant_cpu_ns: u64,
    pub controller_cpu_ns: u64,
    /// The plant's full simulator state at t_seq (what the online planner restores).
    pub snapshot_len: u32,
    pub snapshot: [f64; MAX_SNAPSHOT],
}

/// Adversary → controller: the (perturbed) normalized observation of instant `seq`.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("zo::Observation")]
pub struct Observation {
    pub seq: u64,
    pub stop: u8,
    pub z_len: u32,
    pub z: [f64; MAX_OBS],
    /// The perturbation in it: z = z_true + delta.
    pub delta: [f64; MAX_OBS],
    /// When the adversary released it (CLOCK_MONOTONIC ns).
    pub release_ns: u64,
    /// When the next observation is due (the next instant's wall time; 0: unknown or at once).
    pub next_due_ns: u64,
}

/// Controller → plant: the action for instant `seq`.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("zo::Action")]
pub struct Action {
    pub seq: u64,
    pub act_len: u32,
    pub action: [f64; MAX_ACT],
    /// When the observation it answers was released, and when it was sent.
    pub release_ns: u64,
    pub sent_ns: u64,
    /// Observation release → its arrival at the controller (ns).
    pub observation_hop_ns: u64,
    /// CPU time the controller process had used by its previous action (ns).
    pub cpu_ns: u64,
}

/// A message whose length field claims more entries than its array holds: what a peer of
/// another build, or a corrupted segment, would send. Readers get this, never a panic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message} seq {seq}: {field} = {len} exceeds the message's capacity {capacity}")]
pub struct MessageError {
    pub message: &'static str,
    pub seq: u64,
    pub field: &'static str,
    pub len: u64,
    pub capacity: usize,
}

fn prefix<'a, T>(
    message: &'static str,
    seq: u64,
    field: &'static str,
    data: &'a [T],
    len: u64,
) -> Result<&'a [T], MessageError> {
    data.get(..len as usize).filter(|_| len <= data.len() as u64).ok_or(MessageError {
        message,
        seq,
        field,
        len,
        capacity: data.len(),
    })
}

impl PlantState {
    /// The observation's `obs_len` entries.
    pub fn observation(&self) -> Result<&[f64], MessageError> {
        prefix("PlantState", self.seq, "obs_len", &self.obs, self.obs_len.into())
    }

    /// The simulator snapshot's `snapshot_len` entries.
    pub fn snapshot_state(&self) -> Result<&[f64], MessageError> {
        prefix("PlantState", self.seq, "snapshot_len", &self.snapshot, self.snapshot_len.into())
    }
}

impl Observation {
    /// The perturbed observation's `z_len` entries.
    pub fn perturbed(&self) -> Result<&[f64], MessageError> {
        prefix("Observation", self.seq, "z_len", &self.z, self.z_len.into())
    }

    /// The perturbation's `z_len` entries.
    pub fn perturbation(&self) -> Result<&[f64], MessageError> {
        prefix("Observation", self.seq, "z_len", &self.delta, self.z_len.into())
    }
}

impl Action {
    /// The action's `act_len` entries.
    pub fn values(&self) -> Result<&[f64], MessageError> {
        prefix("Action", self.seq, "act_len", &self.action, self.act_len.into())
    }
}

impl PlantPoses {
    /// Positions (x, y, z) and orientations (w, x, y, z) of the `bodies` bodies.
    pub fn body_poses(&self) -> Result<(&[f64], &[f64]), MessageError> {
        let n = u64::from(self.bodies);
        let pos = prefix("PlantPoses", self.seq, "bodies", &self.pos, n.saturating_mul(3))?;
        let quat = prefix("PlantPoses", self.seq, "bodies", &self.quat, n.saturating_mul(4))?;
        Ok((pos, quat))
    }
}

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

/// Where the replay modes are defined: a schedule's robust search records one, IPC or not.
pub use crate::clock::{monotonic_ns, process_cpu_ns, sleep_until_ns, thread_cpu_ns, wait_until_ns};
pub use crate::schedule::ReplayMode;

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
pub use crate::summary::ThreadTuning as Tuning;

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies what it can of `request` to the calling thread; refusals are reported, not fatal
/// (an unprivileged user cannot have SCHED_FIFO).
pub fn tune_current_thread(request: &TuningRequest) -> Tuning {
    let mut t = Tuning {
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

/// Copies `src` into a fixed message array, zero-padding the rest.
pub fn pack<const N: usize>(src: &[f64]) -> [f64; N] {
    let mut out = [0.0; N];
    out[..src.len()].copy_from_slice(src);
    out
}

#[cfg(test)]
mod message_tests {
    use super::*;

    #[test]
    fn length_fields_are_checked_against_the_arrays() {
        // SAFETY: all-zero bytes are a valid value of these integer/float structs.
        let mut s: PlantState = unsafe { std::mem::zeroed() };
        for (len, ok) in [(0, true), (MAX_OBS as u32, true), (MAX_OBS as u32 + 1, false), (u32::MAX, false)] {
            s.obs_len = len;
            assert_eq!(s.observation().is_ok(), ok, "obs_len {len}");
        }
        s.snapshot_len = MAX_SNAPSHOT as u32 + 1;
        let e = s.snapshot_state().unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "PlantState seq 0: snapshot_len = {} exceeds the message's capacity {MAX_SNAPSHOT}",
                MAX_SNAPSHOT + 1
            )
        );
        let mut a: Action = unsafe { std::mem::zeroed() };
        a.act_len = 3;
        assert_eq!(a.values().unwrap().len(), 3);
        a.act_len = MAX_ACT as u32 + 1;
        assert!(a.values().is_err());
        let mut p: PlantPoses = unsafe { std::mem::zeroed() };
        p.bodies = MAX_BODIES as u32;
        assert_eq!(p.body_poses().unwrap().0.len(), 3 * MAX_BODIES);
        p.bodies = u32::MAX;
        assert!(p.body_poses().is_err());
        let mut o: Observation = unsafe { std::mem::zeroed() };
        o.z_len = MAX_OBS as u32 + 1;
        assert!(o.perturbed().is_err() && o.perturbation().is_err());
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
