//! The controller as the plant hears it: its hello and its actions, checked against the
//! contract (`schedules::contract`).

use schedules::clock::monotonic_ns;
use schedules::contract::{Arrival, CONTRACT_VERSION, ContractError, Hellos, check_action, check_hello};
use schedules::ipc::{Action, Bus, Inbox, WaitStrategy, Wakeup, recv_due};
use schedules::process::Failure;

/// The controller as the plant hears it: its actions, checked against the contract
/// (`schedules::contract`), and when it was last heard from.
pub(crate) struct ControllerInbox {
    pub(crate) actions: Inbox<Action>,
    pub(crate) name: String,
    pub(crate) act_width: usize,
    pub(crate) last_seq: Option<u64>,
    pub(crate) last_heard_ns: u64,
    /// The compute of the latest action received, applied or late (`u64::MAX`: none since
    /// the last report): a controller too slow for the period still shows its compute.
    pub(crate) last_compute_ns: u64,
}

impl ControllerInbox {
    pub(crate) fn broke(&self, e: ContractError) -> Failure {
        Failure::Runtime(anyhow::anyhow!("the controller `{}` broke the contract: {e}", self.name))
    }

    /// Waits for action `seq` until `give_up_ns`; an earlier observation's answer arriving
    /// late is dropped (faithful actuation already held the action before it).
    pub(crate) fn await_action(
        &mut self,
        wake: &Wakeup,
        wait: WaitStrategy,
        seq: u64,
        give_up_ns: u64,
    ) -> Result<Option<(Action, u64)>, Failure> {
        while let Some(a) = recv_due(&self.actions, wake, wait, 0, give_up_ns)? {
            let arrived = monotonic_ns();
            let verdict = check_action(&a, self.act_width, self.last_seq, seq).map_err(|e| self.broke(e))?;
            self.last_seq = Some(a.seq);
            self.last_heard_ns = arrived;
            self.last_compute_ns = match a.observation_hop_ns {
                0 => u64::MAX,
                hop => a.sent_ns.saturating_sub(a.release_ns.saturating_add(hop)),
            };
            if verdict == Arrival::Current {
                return Ok(Some((a, arrived)));
            }
        }
        Ok(None)
    }

    /// Waits for the controller's hello and checks it against the plant's widths.
    pub(crate) fn await_hello(
        &self,
        bus: &Bus,
        wake: &Wakeup,
        obs_width: usize,
        timeout_s: f64,
    ) -> Result<(), Failure> {
        let hellos = bus.inbox::<Hellos>()?;
        let give_up = monotonic_ns() + (timeout_s * 1e9) as u64;
        let Some(hello) = recv_due(&hellos, wake, WaitStrategy::Event, 0, give_up)? else {
            bail!(
                "the controller `{}` did not connect within {timeout_s:.1} s (no hello; contract version {CONTRACT_VERSION}, schedules/IPC.md)",
                self.name
            );
        };
        check_hello(&hello, obs_width, self.act_width).map_err(|e| self.broke(e))
    }
}
