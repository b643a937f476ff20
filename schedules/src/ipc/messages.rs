//! The loop's messages: fixed-size `#[repr(C)]` values read in place from shared memory,
//! with their capacity limits and the checks a reader makes of a peer's lengths.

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
