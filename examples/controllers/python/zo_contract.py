"""The Zero-One testbed's controller contract (schedules/IPC.md) in Python, on the official
iceoryx2 bindings (PyPI `iceoryx2` 0.10, the crate's release line).

The ctypes structures mirror the Rust payloads in schedules/src/ipc.rs and
schedules/src/contract.rs field for field (`#[repr(C)]` and ctypes lay them out alike), and
their `type_name()` is the Rust `#[type_name]`, so iceoryx2 lets both sides open the same
services. `ControllerLink` does what the Rust client does: say hello to the plant, then wait
for each observation (sleep until it is due, poll, fall back to the wake-up event) and send
the action answering it.
"""

import ctypes
import os
import time

import iceoryx2 as iox

CONTRACT_VERSION = 1
MAX_OBS, MAX_ACT, NAME_BYTES = 384, 32, 64
# The services' settings every participant opens them with (schedules/IPC.md, "Services").
SUBSCRIBER_MAX_BUFFER_SIZE = 4096
# The polling wait wakes this long before a message is due (schedules::ipc::POLL_LEAD_NS).
POLL_LEAD_NS = 100_000


class ControllerHello(ctypes.Structure):
    _fields_ = [
        ("contract_version", ctypes.c_uint32),
        ("obs_width", ctypes.c_uint32),
        ("act_width", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("name", ctypes.c_uint8 * NAME_BYTES),
    ]

    @staticmethod
    def type_name() -> str:
        return "zo::ControllerHello"


class Observation(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stop", ctypes.c_uint8),
        ("z_len", ctypes.c_uint32),
        ("z", ctypes.c_double * MAX_OBS),
        ("delta", ctypes.c_double * MAX_OBS),
        ("release_ns", ctypes.c_uint64),
        ("next_due_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "zo::Observation"


class Action(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("act_len", ctypes.c_uint32),
        ("action", ctypes.c_double * MAX_ACT),
        ("release_ns", ctypes.c_uint64),
        ("sent_ns", ctypes.c_uint64),
        ("observation_hop_ns", ctypes.c_uint64),
        ("cpu_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "zo::Action"


def monotonic_ns() -> int:
    # CLOCK_MONOTONIC, the clock of every timestamp in the messages.
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class ContractError(Exception):
    pass


PR_SET_TIMERSLACK = 29  # <linux/prctl.h>


def tune_current_thread(env=os.environ):
    """Tunes the calling thread as the built-in processes tune theirs (schedules/IPC.md, "The
    real-time thread"): 1 ns timer slack (Linux's default of 50 µs makes a sleep end up to
    50 µs late), pinned to ZO_CPU when zo gives one, SCHED_FIFO 50 where permitted. Returns
    whether SCHED_FIFO was granted. Threads started afterwards inherit the policy, so start
    helper threads first."""
    libc = ctypes.CDLL(None, use_errno=True)
    zero = ctypes.c_ulong(0)
    libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(1), zero, zero, zero)
    if env.get("ZO_CPU"):
        os.sched_setaffinity(0, {int(env["ZO_CPU"])})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        return True
    except PermissionError:
        return False  # not permitted: the ordinary policy, as the built-in processes keep then


class ControllerLink:
    """One controller's connection to a run, configured from the environment zo gives it.
    Like the C library's zo_connect, it tunes the thread that creates it first
    (`tune_current_thread`; `tune=False` leaves the thread as it is)."""

    def __init__(self, env=os.environ, contract_version=CONTRACT_VERSION, claimed_obs_width=None, tune=True):
        if tune:
            tune_current_thread(env)
        def var(name):
            if name not in env:
                raise ContractError(f"environment variable {name} is not set (start this under zo --controller-cmd)")
            return env[name]

        zo_version = int(var("ZO_CONTRACT_VERSION"))
        if zo_version != CONTRACT_VERSION:
            raise ContractError(
                f"zo speaks contract version {zo_version}; this controller speaks version {CONTRACT_VERSION}")
        self.session = var("ZO_SESSION")
        self.obs_width = int(var("ZO_OBS_WIDTH"))
        self.act_width = int(var("ZO_ACT_WIDTH"))
        self.poll = var("ZO_WAIT") == "poll"
        self.window_ns = int(float(var("ZO_POLL_WINDOW_US")) * 1e3)
        self.timeout_ns = int(float(var("ZO_TIMEOUT_S")) * 1e9)
        self.name = env.get("ZO_CONTROLLER_NAME", "python controller")
        iox.set_log_level(iox.LogLevel.Error)
        node_name = iox.NodeName.new(f"zo-{self.session}-controller")
        self.node = iox.NodeBuilder.new().name(node_name).create(iox.ServiceType.Ipc)

        # The hello first: a plant of another contract refuses it by name before any service
        # whose layout may differ is opened.
        hello_service = self._pubsub("controller/hello", ControllerHello)
        hello = hello_service.publisher_builder().create()
        plant_wake = self._event("plant/wake").notifier_builder().create()
        give_up = monotonic_ns() + self.timeout_ns
        while hello_service.dynamic_config.number_of_subscribers == 0:
            if monotonic_ns() > give_up:
                raise ContractError("the plant did not listen for the hello in time")
            time.sleep(0.001)
        name = self.name.encode()[:NAME_BYTES]
        obs_width = self.obs_width if claimed_obs_width is None else claimed_obs_width
        greeting = ControllerHello(contract_version, obs_width, self.act_width, os.getpid(),
                                   (ctypes.c_uint8 * NAME_BYTES)(*name))
        sample = hello.loan_uninit().write_payload(greeting)
        sample.send()
        plant_wake.notify()
        self._keep = (hello_service, hello)

        self.listener = self._event("controller/wake").listener_builder().create()
        self.actions_service = self._pubsub("controller/action", Action)
        self.actions = self.actions_service.publisher_builder().create()
        self.plant_wake = plant_wake
        obs_service = self._pubsub("adversary/observation", Observation)
        self.observations = obs_service.subscriber_builder().buffer_size(SUBSCRIBER_MAX_BUFFER_SIZE).create()
        self._obs_service = obs_service
        self.next_due_ns = 0
        self.cpu_ns = 0
        self.undrained = 0

    def _service_name(self, service):
        return iox.ServiceName.new(f"zo/{self.session}/{service}")

    def _pubsub(self, service, payload):
        return (self.node.service_builder(self._service_name(service))
                .publish_subscribe(payload)
                .subscriber_max_buffer_size(SUBSCRIBER_MAX_BUFFER_SIZE)
                .open_or_create())

    def _event(self, service):
        return self.node.service_builder(self._service_name(service)).event().open_or_create()

    def _receive(self):
        sample = self.observations.receive()
        return sample

    def next(self):
        """The next observation as (seq, z as a list, release_ns, arrived_ns), or None when
        the run is over. Sleeps until it is due, polls, then blocks on the wake-up event."""
        give_up = monotonic_ns() + self.timeout_ns
        sample = self._receive()
        if sample is None and self.poll:
            wake_at = min(self.next_due_ns - POLL_LEAD_NS, give_up)
            now = monotonic_ns()
            if now < wake_at:
                time.sleep((wake_at - now) * 1e-9)
            poll_until = min(max(self.next_due_ns, monotonic_ns()) + self.window_ns, give_up)
            while sample is None:
                sample = self._receive()
                if sample is None:
                    if monotonic_ns() >= poll_until:
                        break
                    os.sched_yield()
        while sample is None:
            self.listener.try_wait()
            sample = self._receive()
            if sample is not None:
                break
            now = monotonic_ns()
            if now >= give_up:
                raise ContractError(f"no observation for {self.timeout_ns / 1e9:.1f} s: the run has stopped or died")
            self.listener.timed_wait(iox.Duration.from_nanos(min(give_up - now, 50_000_000)))
        # Behind? Answer the newest observation waiting: the older ones are stale (only
        # faithful actuation releases one before the last was answered).
        while (newer := self._receive()) is not None:
            sample = newer
        arrived = monotonic_ns()
        o = sample.payload().contents
        if o.stop:
            return None
        if o.z_len != self.obs_width:
            raise ContractError(f"observation {o.seq}: z_len {o.z_len}, the contract said {self.obs_width}")
        z = o.z[:o.z_len]
        seq, release, self.next_due_ns = o.seq, o.release_ns, o.next_due_ns
        del o, sample  # the slot in shared memory goes back
        return seq, z, release, arrived

    def send(self, seq, action, release_ns, arrived_ns, width=None):
        """Sends the action answering observation `seq` (`width` overrides act_len: tests)."""
        msg = Action()
        msg.seq = seq
        msg.act_len = len(action) if width is None else width
        for i, a in enumerate(action):
            msg.action[i] = a
        msg.release_ns = release_ns
        msg.observation_hop_ns = max(arrived_ns - release_ns, 0)
        msg.cpu_ns = self.cpu_ns
        msg.sent_ns = monotonic_ns()
        self.actions.loan_uninit().write_payload(msg).send()
        self.plant_wake.notify()
        self.undrained += 1
        if self.undrained >= 32:
            self.listener.try_wait()
            self.undrained = 0
        self.cpu_ns = time.clock_gettime_ns(time.CLOCK_PROCESS_CPUTIME_ID)
