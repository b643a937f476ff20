//! The adversary's ends of the run's services: the plant's states in, the requests to the
//! plant and the observations to the controller out.

use std::time::{Duration, Instant};

use schedules::clock::monotonic_ns;
use schedules::ipc::{
    Bus, Inbox, MAX_OBS, Observation, Observations, Outbox, Participant, PlantState, Received, Requests, StateRequest,
    States, WaitStrategy, Wakeup, recv_due_in_place,
};
use schedules::process::Failure;

use super::Args;

/// The services, once the plant and the controller (and the recorder, when there is one)
/// listen.
pub struct Endpoints {
    pub wake: Wakeup,
    pub states: Inbox<PlantState>,
    pub to_controller: Outbox<Observation>,
    pub to_plant: Outbox<StateRequest>,
}

/// Whether a state answering instant `answer` is the plant's answer to a request resent for
/// an instant before `asked`: such a state is stale and skipped.
pub fn is_stale(answer: u64, asked: u64) -> bool {
    answer < asked
}

impl Endpoints {
    /// Opens the services of `args.session` and waits (up to `timeout`) until every reader
    /// of the requests and the observations has connected.
    pub fn connect(args: &Args, timeout: Duration) -> Result<Endpoints, Failure> {
        let bus = Bus::join(&args.session, Participant::Adversary)?;
        let wake = bus.wakeup(Participant::Adversary)?;
        let states = bus.inbox::<States>()?;
        let to_controller = bus.outbox::<Observations>(Participant::Controller)?;
        let to_plant = bus.outbox::<Requests>(Participant::Plant)?;
        let since = Instant::now();
        let readers = 1 + args.recorder as usize;
        while to_plant.readers() < readers || to_controller.readers() < readers {
            if since.elapsed() > timeout {
                bail!("the plant or the controller did not connect within {:.1} s", args.timeout_s);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(Endpoints { wake, states, to_controller, to_plant })
    }

    /// The plant's state for `request`'s instant, due at `planned_ns`. A request sent while
    /// a subscriber was still connecting can be lost, so it is sent again every 200 ms past
    /// its instant (the plant answers a repeated request with the state it already
    /// reported); silence past `timeout` is the plant's failure.
    pub fn await_state(
        &self,
        wait: WaitStrategy,
        request: &StateRequest,
        planned_ns: u64,
        timeout: Duration,
    ) -> Result<Received<PlantState>, Failure> {
        let mut asked = monotonic_ns();
        let waiting_since = asked;
        loop {
            let due = planned_ns.max(asked);
            // Read in place: of its 11 KB, the loop reads the observation and snapshot prefixes.
            match recv_due_in_place(&self.states, &self.wake, wait, planned_ns, due + 200_000_000)? {
                Some(s) if is_stale(s.seq, request.seq) => continue,
                Some(s) => return Ok(s),
                None => {}
            }
            if monotonic_ns().saturating_sub(planned_ns.max(waiting_since)) > timeout.as_nanos() as u64 {
                bail!("no state from the plant for {:.1} s: it has stopped or died", timeout.as_secs_f64());
            }
            self.to_plant.send(StateRequest { sent_ns: monotonic_ns(), ..*request })?;
            asked = monotonic_ns();
        }
    }

    /// The stop messages that end the plant's and the controller's loops.
    pub fn send_stops(&self, t0: u64) -> Result<(), Failure> {
        self.to_plant.send(StateRequest {
            seq: u64::MAX,
            gamma: 0.0,
            t0_ns: t0,
            planned_ns: 0,
            sent_ns: 0,
            stop: 1,
        })?;
        let none = [0.0; MAX_OBS];
        self.to_controller.send(Observation {
            seq: u64::MAX,
            stop: 1,
            z_len: 0,
            z: none,
            delta: none,
            release_ns: 0,
            next_due_ns: 0,
        })?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::is_stale;

    #[test]
    fn only_answers_to_earlier_instants_are_stale() {
        assert!(is_stale(4, 5));
        assert!(is_stale(0, 1));
        assert!(!is_stale(5, 5), "the answer to the instant asked for is current");
        // A later seq is not stale: the loop's protocol check refuses it with its own error.
        assert!(!is_stale(6, 5));
    }
}
