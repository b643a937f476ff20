//! The controller's side of the real-time loop, as a contract any program can keep: what a
//! controller process is told at start (environment variables), the hello it opens with
//! (a version both sides check), and the client that our own controller, the C ABI
//! (`controller/c_abi`) and, by transcription, the Python example use. `schedules/IPC.md`
//! documents it for people; its tables are checked against these types by a test.
//!
//! A controller is judged by the plant, which receives its actions: the hello must name
//! this contract's version and the plant's widths, and every action must answer an
//! observation (its `seq`), be exactly as wide as the plant's actions, hold only finite
//! numbers, and come after the controller's previous action. Anything else stops the run
//! with a message naming the controller and the field ([`check_hello`], [`check_action`]).

use std::time::Duration;

use iceoryx2::prelude::*;

use crate::ipc::{
    Action, Actions, Bus, Inbox, IpcError, MAX_ACT, MAX_OBS, Observation, Observations, Outbox, Participant, Received,
    WaitStrategy, Wakeup, monotonic_ns, pack, process_cpu_ns, recv_due_in_place,
};

/// The contract's version. It changes whenever a message's layout, a service's name or
/// settings, or the sequence of an instant changes; a controller of another version is
/// refused at connect, by the plant (from its hello) and by our client libraries (from
/// [`ENV_CONTRACT_VERSION`]).
pub const CONTRACT_VERSION: u32 = 1;

/// The environment a controller process starts with (`zo replay --controller-cmd`).
pub const ENV_SESSION: &str = "ZO_SESSION";
pub const ENV_CONTRACT_VERSION: &str = "ZO_CONTRACT_VERSION";
/// The observation width (z's entries) and the action width the plant takes.
pub const ENV_OBS_WIDTH: &str = "ZO_OBS_WIDTH";
pub const ENV_ACT_WIDTH: &str = "ZO_ACT_WIDTH";
/// The victim bundle the run was given (a controller may run it, or ignore it).
pub const ENV_POLICY: &str = "ZO_POLICY";
/// How the built-in processes wait (`poll` or `event`) and the polling window (µs).
pub const ENV_WAIT: &str = "ZO_WAIT";
pub const ENV_POLL_WINDOW_US: &str = "ZO_POLL_WINDOW_US";
/// The silence limit (s): a controller that hears nothing for this long should exit 1.
pub const ENV_TIMEOUT_S: &str = "ZO_TIMEOUT_S";
/// The CPU to pin the controller's real-time thread to (absent: no pinning).
pub const ENV_CPU: &str = "ZO_CPU";
/// The name the run's messages give the controller (its command line).
pub const ENV_CONTROLLER_NAME: &str = "ZO_CONTROLLER_NAME";

/// How many bytes of the controller's name a hello carries.
pub const NAME_BYTES: usize = 64;

/// Controller → plant, once, before anything else: who is speaking, which contract, and
/// the widths it will use. Its layout never changes, so that any version can read any
/// other's hello and name both versions.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("zo::ControllerHello")]
pub struct ControllerHello {
    pub contract_version: u32,
    pub obs_width: u32,
    pub act_width: u32,
    pub pid: u32,
    /// UTF-8, NUL-padded (truncated to [`NAME_BYTES`]).
    pub name: [u8; NAME_BYTES],
}

impl ControllerHello {
    pub fn new(obs_width: usize, act_width: usize, name: &str) -> ControllerHello {
        let mut bytes = [0u8; NAME_BYTES];
        let mut end = name.len().min(NAME_BYTES);
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&name.as_bytes()[..end]);
        ControllerHello {
            contract_version: CONTRACT_VERSION,
            obs_width: obs_width as u32,
            act_width: act_width as u32,
            pid: std::process::id(),
            name: bytes,
        }
    }

    /// The name, up to its first NUL (lossy UTF-8).
    pub fn name(&self) -> String {
        let end = self.name.iter().position(|&b| b == 0).unwrap_or(NAME_BYTES);
        String::from_utf8_lossy(&self.name[..end]).into_owned()
    }
}

crate::ipc::channel!(
    /// The controller's hello, to the plant.
    Hellos: Hello => ControllerHello
);

/// A controller that broke the contract: what it sent, named for the user.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContractError {
    #[error(
        "speaks contract version {theirs}; this zo speaks version {ours} (rebuild the controller against this release's schedules/IPC.md)"
    )]
    Version { theirs: u32, ours: u32 },
    #[error("hello: {field} = {theirs}, the plant's are {ours} wide")]
    HelloWidth { field: &'static str, theirs: u32, ours: usize },
    #[error("action {seq}: act_len = {len}, the plant's actions are {width} wide")]
    Width { seq: u64, len: u32, width: usize },
    #[error("action {seq}: action[{index}] = {value} (every entry must be a finite number)")]
    NotFinite { seq: u64, index: usize, value: f64 },
    #[error(
        "action {seq} after action {last}: a stale sequence number (each action answers a later observation than the one before)"
    )]
    Stale { seq: u64, last: u64 },
    #[error("action {seq} answers no observation released yet (the latest is {awaited})")]
    Ahead { seq: u64, awaited: u64 },
}

/// Checks a hello against this contract and the plant's widths.
pub fn check_hello(hello: &ControllerHello, obs_width: usize, act_width: usize) -> Result<(), ContractError> {
    if hello.contract_version != CONTRACT_VERSION {
        return Err(ContractError::Version { theirs: hello.contract_version, ours: CONTRACT_VERSION });
    }
    for (field, theirs, ours) in [("obs_width", hello.obs_width, obs_width), ("act_width", hello.act_width, act_width)]
    {
        if theirs as usize != ours {
            return Err(ContractError::HelloWidth { field, theirs, ours });
        }
    }
    Ok(())
}

/// What an action that keeps the contract is to a plant waiting for action `awaited`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// The one awaited.
    Current,
    /// An earlier observation's answer, arriving after the plant gave up on it (faithful
    /// actuation): dropped, its instant already counted as a deadline miss.
    Late,
}

/// Checks action `a` from a controller whose previous action was `last`, while the plant
/// awaits the answer to observation `awaited`.
pub fn check_action(a: &Action, act_width: usize, last: Option<u64>, awaited: u64) -> Result<Arrival, ContractError> {
    if a.act_len as usize != act_width {
        return Err(ContractError::Width { seq: a.seq, len: a.act_len, width: act_width });
    }
    if let Some((index, &value)) = a.action[..act_width].iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ContractError::NotFinite { seq: a.seq, index, value });
    }
    if let Some(last) = last.filter(|&last| a.seq <= last) {
        return Err(ContractError::Stale { seq: a.seq, last });
    }
    match a.seq.cmp(&awaited) {
        std::cmp::Ordering::Equal => Ok(Arrival::Current),
        std::cmp::Ordering::Less => Ok(Arrival::Late),
        std::cmp::Ordering::Greater => Err(ContractError::Ahead { seq: a.seq, awaited }),
    }
}

/// What a controller needs to connect.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    pub session: String,
    pub name: String,
    pub obs_width: usize,
    pub act_width: usize,
    pub wait: WaitStrategy,
    /// How long connecting, and each wait for an observation, may take.
    pub timeout: Duration,
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("environment variable {name}: {problem}")]
    Env { name: &'static str, problem: String },
    #[error("zo speaks contract version {zo}; this controller library speaks version {ours}")]
    Version { zo: u32, ours: u32 },
    #[error("observations are {obs} wide and actions {act}; messages carry {MAX_OBS} and {MAX_ACT}")]
    TooWide { obs: usize, act: usize },
    #[error("the plant did not listen for the hello within {0:.1} s")]
    NoPlant(f64),
    #[error("no observation for {0:.1} s: the run has stopped or died")]
    Silence(f64),
    #[error("the adversary sent observation {seq} with {field}: {problem}")]
    BadObservation { seq: u64, field: &'static str, problem: String },
    #[error("the action is {got} wide; the plant's actions are {want} wide")]
    ActionWidth { got: usize, want: usize },
    #[error("no observation was received to answer")]
    NothingToAnswer,
}

impl LinkConfig {
    /// The configuration `zo` hands a controller process in its environment.
    pub fn from_env() -> Result<LinkConfig, LinkError> {
        fn var(name: &'static str) -> Result<String, LinkError> {
            std::env::var(name).map_err(|e| LinkError::Env { name, problem: e.to_string() })
        }
        fn parsed<T: std::str::FromStr>(name: &'static str) -> Result<T, LinkError>
        where
            T::Err: std::fmt::Display,
        {
            let v = var(name)?;
            v.parse().map_err(|e| LinkError::Env { name, problem: format!("'{v}': {e}") })
        }
        let version: u32 = parsed(ENV_CONTRACT_VERSION)?;
        if version != CONTRACT_VERSION {
            return Err(LinkError::Version { zo: version, ours: CONTRACT_VERSION });
        }
        let window: f64 = parsed(ENV_POLL_WINDOW_US)?;
        let wait = match var(ENV_WAIT)?.as_str() {
            "poll" => WaitStrategy::poll(window),
            "event" => WaitStrategy::Event,
            other => {
                return Err(LinkError::Env { name: ENV_WAIT, problem: format!("'{other}': expected poll or event") });
            }
        };
        let timeout_s: f64 = parsed(ENV_TIMEOUT_S)?;
        if !(timeout_s.is_finite() && timeout_s > 0.0) {
            return Err(LinkError::Env { name: ENV_TIMEOUT_S, problem: format!("{timeout_s}: must be > 0") });
        }
        Ok(LinkConfig {
            session: var(ENV_SESSION)?,
            name: std::env::var(ENV_CONTROLLER_NAME).unwrap_or_else(|_| "controller".into()),
            obs_width: parsed(ENV_OBS_WIDTH)?,
            act_width: parsed(ENV_ACT_WIDTH)?,
            wait,
            timeout: Duration::from_secs_f64(timeout_s),
        })
    }
}

/// One observation, read in place in shared memory, and when it arrived.
pub struct Delivered {
    pub observation: Received<Observation>,
    pub arrived_ns: u64,
}

impl std::fmt::Debug for Delivered {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Delivered").field("seq", &self.observation.seq).finish()
    }
}

/// What waiting for the next observation gave.
#[derive(Debug)]
pub enum Next {
    Observation(Delivered),
    /// The run is over: exit 0.
    Stop,
    /// Nothing before the deadline the caller gave.
    Timeout,
}

/// A controller's connection to a run: the hello sent, the observations' inbox and the
/// actions' outbox open.
pub struct ControllerLink {
    config: LinkConfig,
    wake: Wakeup,
    observations: Inbox<Observation>,
    actions: Outbox<Action>,
    /// When the next observation is due (0: at once), from the last one.
    next_due_ns: u64,
    /// The observation being answered: its seq, release and arrival.
    answering: Option<(u64, u64, u64)>,
    cpu_ns: u64,
    /// Observations skipped because a newer one was waiting.
    skipped: u64,
    _bus: Bus,
}

impl std::fmt::Debug for ControllerLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerLink").field("config", &self.config).finish()
    }
}

impl ControllerLink {
    /// Says hello to the plant (waiting until it listens), then opens the observations'
    /// inbox and the actions' outbox. The hello goes first so that a controller of another
    /// contract is refused by name before any service of a changed layout is opened.
    pub fn connect(config: LinkConfig) -> Result<ControllerLink, LinkError> {
        if config.obs_width > MAX_OBS || config.act_width > MAX_ACT {
            return Err(LinkError::TooWide { obs: config.obs_width, act: config.act_width });
        }
        let bus = Bus::join(&config.session, Participant::Controller)?;
        let hello = bus.outbox::<Hellos>(Participant::Plant)?;
        let give_up = std::time::Instant::now() + config.timeout;
        while hello.readers() == 0 {
            if std::time::Instant::now() > give_up {
                return Err(LinkError::NoPlant(config.timeout.as_secs_f64()));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        hello.send(ControllerHello::new(config.obs_width, config.act_width, &config.name))?;
        let wake = bus.wakeup(Participant::Controller)?;
        let actions = bus.outbox::<Actions>(Participant::Plant)?;
        let observations = bus.inbox::<Observations>()?;
        Ok(ControllerLink {
            config,
            wake,
            observations,
            actions,
            next_due_ns: 0,
            answering: None,
            cpu_ns: 0,
            skipped: 0,
            _bus: bus,
        })
    }

    pub fn config(&self) -> &LinkConfig {
        &self.config
    }

    /// How many observations were skipped for a newer one so far.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Waits for the next observation until `give_up_ns` (CLOCK_MONOTONIC), sleeping
    /// until it is due and then polling, as the configured wait says. A controller that has
    /// fallen behind gets the newest observation waiting: the older ones are stale (only
    /// faithful actuation releases an observation before the last one was answered).
    pub fn next(&mut self, give_up_ns: u64) -> Result<Next, LinkError> {
        let wait = self.config.wait;
        let Some(mut o) = recv_due_in_place(&self.observations, &self.wake, wait, self.next_due_ns, give_up_ns)? else {
            return Ok(Next::Timeout);
        };
        while let Some(newer) = self.observations.try_recv_in_place()? {
            o = newer;
            self.skipped += 1;
        }
        let arrived_ns = monotonic_ns();
        if o.stop != 0 {
            return Ok(Next::Stop);
        }
        let bad = |field, problem: String| LinkError::BadObservation { seq: o.seq, field, problem };
        let z = o.perturbed().map_err(|e| bad("z_len", e.to_string()))?;
        if z.len() != self.config.obs_width {
            return Err(bad("z_len", format!("{} entries, the contract said {}", z.len(), self.config.obs_width)));
        }
        self.next_due_ns = o.next_due_ns;
        self.answering = Some((o.seq, o.release_ns, arrived_ns));
        Ok(Next::Observation(Delivered { observation: o, arrived_ns }))
    }

    /// [`ControllerLink::next`] with the configured silence limit: a silent run is an error.
    pub fn next_or_silence(&mut self) -> Result<Option<Delivered>, LinkError> {
        let limit = self.config.timeout;
        match self.next(monotonic_ns() + limit.as_nanos() as u64)? {
            Next::Observation(d) => Ok(Some(d)),
            Next::Stop => Ok(None),
            Next::Timeout => Err(LinkError::Silence(limit.as_secs_f64())),
        }
    }

    /// Sends the action answering the last observation received.
    pub fn send(&mut self, action: &[f64]) -> Result<(), LinkError> {
        // A wrong width is refused with the observation still there to answer.
        if action.len() != self.config.act_width {
            return Err(LinkError::ActionWidth { got: action.len(), want: self.config.act_width });
        }
        let (seq, release_ns, arrived_ns) = self.answering.take().ok_or(LinkError::NothingToAnswer)?;
        self.actions.send(Action {
            seq,
            act_len: action.len() as u32,
            action: pack(action),
            release_ns,
            sent_ns: monotonic_ns(),
            observation_hop_ns: arrived_ns.saturating_sub(release_ns),
            cpu_ns: self.cpu_ns,
        })?;
        // Off the critical path: the notifications the polls left, and the CPU clock.
        self.wake.drain_now_and_then()?;
        self.cpu_ns = process_cpu_ns();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::Channel;

    fn action(seq: u64, values: &[f64]) -> Action {
        Action {
            seq,
            act_len: values.len() as u32,
            action: pack(values),
            release_ns: 0,
            sent_ns: 0,
            observation_hop_ns: 0,
            cpu_ns: 0,
        }
    }

    #[test]
    fn actions_are_judged_by_width_finiteness_and_order() {
        assert_eq!(check_action(&action(3, &[0.1, 0.2]), 2, Some(2), 3), Ok(Arrival::Current));
        assert_eq!(check_action(&action(0, &[0.1, 0.2]), 2, None, 0), Ok(Arrival::Current));
        assert_eq!(check_action(&action(2, &[0.1, 0.2]), 2, Some(1), 3), Ok(Arrival::Late));
        let e = check_action(&action(3, &[0.1]), 2, Some(2), 3).unwrap_err();
        assert_eq!(e.to_string(), "action 3: act_len = 1, the plant's actions are 2 wide");
        let e = check_action(&action(3, &[0.1, f64::NAN]), 2, Some(2), 3).unwrap_err();
        assert_eq!(e.to_string(), "action 3: action[1] = NaN (every entry must be a finite number)");
        assert!(matches!(
            check_action(&action(3, &[f64::INFINITY, 0.0]), 2, None, 3),
            Err(ContractError::NotFinite { .. })
        ));
        let e = check_action(&action(2, &[0.1, 0.2]), 2, Some(2), 3).unwrap_err();
        assert_eq!(e, ContractError::Stale { seq: 2, last: 2 });
        assert_eq!(
            check_action(&action(4, &[0.1, 0.2]), 2, Some(2), 3).unwrap_err(),
            ContractError::Ahead { seq: 4, awaited: 3 }
        );
        let mut wide = action(3, &[0.0; 2]);
        wide.act_len = u32::MAX;
        assert!(matches!(check_action(&wide, 2, None, 3), Err(ContractError::Width { .. })));
    }

    #[test]
    fn hellos_name_both_versions_and_the_width_at_fault() {
        let ok = ControllerHello::new(17, 6, "python3 zo_controller.py");
        assert_eq!(ok.name(), "python3 zo_controller.py");
        assert_eq!(check_hello(&ok, 17, 6), Ok(()));
        let e = check_hello(&ControllerHello { contract_version: 7, ..ok }, 17, 6).unwrap_err();
        assert!(e.to_string().starts_with("speaks contract version 7; this zo speaks version 1"), "{e}");
        let e = check_hello(&ok, 17, 3).unwrap_err();
        assert_eq!(e.to_string(), "hello: act_width = 6, the plant's are 3 wide");
        // A long name is cut at a character boundary.
        let long = ControllerHello::new(1, 1, &"é".repeat(40));
        assert_eq!(long.name(), "é".repeat(32));
    }

    /// (field, offset, size) of each named field, in declaration order.
    macro_rules! layout {
        ($t:ty, $($field:ident),+) => {{
            // SAFETY: all-zero bytes are a valid value of these integer/float structs.
            let v: $t = unsafe { std::mem::zeroed() };
            vec![$((stringify!($field).to_string(), std::mem::offset_of!($t, $field), std::mem::size_of_val(&v.$field))),+]
        }};
    }

    /// A message's type name, size, alignment and (field, offset, size) rows.
    type Layout = (String, usize, usize, Vec<(String, usize, usize)>);

    /// The tables of IPC.md's "### `zo::NAME` (N bytes, alignment A)" sections.
    fn documented() -> Vec<Layout> {
        let doc = include_str!("../IPC.md");
        let mut out = vec![];
        for section in doc.split("\n### `").skip(1) {
            let (head, body) = section.split_once('\n').unwrap();
            let (name, rest) = head.split_once("` (").unwrap();
            let nums: Vec<usize> = rest
                .split(|c: char| !c.is_ascii_digit())
                .filter(|t| !t.is_empty())
                .map(|t| t.parse().unwrap())
                .collect();
            let rows = body
                .lines()
                .filter(|l| l.starts_with("| `"))
                .map(|l| {
                    let cells: Vec<&str> = l.split('|').map(|c| c.trim().trim_matches('`')).collect();
                    (cells[1].to_string(), cells[3].parse().unwrap(), cells[4].parse().unwrap())
                })
                .collect();
            out.push((name.to_string(), nums[0], nums[1], rows));
        }
        out
    }

    fn type_name<T: ZeroCopySend>() -> &'static str {
        // SAFETY: type_name has no preconditions; it is unsafe only to implement.
        unsafe { <T as ZeroCopySend>::type_name() }
    }

    #[test]
    fn ipc_md_matches_the_types() {
        let compiled = [
            (
                type_name::<ControllerHello>(),
                size_of::<ControllerHello>(),
                align_of::<ControllerHello>(),
                layout!(ControllerHello, contract_version, obs_width, act_width, pid, name),
            ),
            (
                type_name::<Observation>(),
                size_of::<Observation>(),
                align_of::<Observation>(),
                layout!(Observation, seq, stop, z_len, z, delta, release_ns, next_due_ns),
            ),
            (
                type_name::<Action>(),
                size_of::<Action>(),
                align_of::<Action>(),
                layout!(Action, seq, act_len, action, release_ns, sent_ns, observation_hop_ns, cpu_ns),
            ),
        ];
        let doc = documented();
        assert_eq!(doc.len(), compiled.len(), "IPC.md documents {} messages", doc.len());
        for ((name, size, align, fields), (dname, dsize, dalign, dfields)) in compiled.iter().zip(&doc) {
            assert_eq!((*name, *size, *align), (dname.as_str(), *dsize, *dalign), "IPC.md's {dname} heading");
            assert_eq!(fields, dfields, "IPC.md's {name} table");
        }
        let text = include_str!("../IPC.md");
        for constant in [
            format!("# The controller contract (version {CONTRACT_VERSION})"),
            format!("`CONTRACT_VERSION = {CONTRACT_VERSION}`"),
            format!("`MAX_OBS = {MAX_OBS}`"),
            format!("`MAX_ACT = {MAX_ACT}`"),
            format!("`NAME_BYTES = {NAME_BYTES}`"),
            format!("`subscriber_max_buffer_size = {}`", crate::ipc::SUBSCRIBER_BUFFER),
            format!("`buffer_size = {}`", crate::ipc::SUBSCRIBER_BUFFER),
            format!("`zo-<session>-{}`", Participant::Controller.name()),
            format!("every {}nd message", crate::ipc::DRAIN_EVERY),
            "100 µs before the due".to_string(),
        ] {
            assert!(text.contains(&constant), "IPC.md does not say {constant}");
        }
        assert_eq!(crate::ipc::POLL_LEAD_NS, 100_000);
        // The services a controller touches, as the Rust side names them.
        for (service, payload) in [
            (Hellos::TOPIC.as_str(), type_name::<ControllerHello>()),
            (Observations::TOPIC.as_str(), type_name::<Observation>()),
            (Actions::TOPIC.as_str(), type_name::<Action>()),
        ] {
            let row = format!("| `{}` | publish-subscribe | `{payload}` |", service.trim_start_matches('/'));
            assert!(text.contains(&row), "IPC.md has no row {row}");
            assert_eq!(crate::ipc::service_name("S", service), format!("zo/S/{}", service.trim_start_matches('/')));
        }
        for who in [Participant::Controller, Participant::Plant] {
            assert!(text.contains(&format!("| `{}/wake` | event |", who.name())), "IPC.md: {}/wake", who.name());
        }
        for var in [
            ENV_SESSION,
            ENV_CONTRACT_VERSION,
            ENV_OBS_WIDTH,
            ENV_ACT_WIDTH,
            ENV_POLICY,
            ENV_WAIT,
            ENV_POLL_WINDOW_US,
            ENV_TIMEOUT_S,
            ENV_CPU,
            ENV_CONTROLLER_NAME,
        ] {
            assert!(text.contains(&format!("| `{var}` |")), "IPC.md does not document {var}");
        }
    }
}
