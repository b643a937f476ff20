//! The `zo.*` messages of a recording: one struct per topic, encoded as protobuf with the
//! schema the SDK derives from the struct itself (schema names `plantstate.PlantState` and
//! so on: the derive names a message's package after it). Field names are the ones the
//! Foxglove layout's message paths use (`/plant/state.reward`).

pub use crate::packed::Packed;
use foxglove::Encode;

/// `/adversary/request`: the instant the adversary asked the plant for.
#[derive(Debug, Clone, PartialEq, Encode)]
pub struct StateRequest {
    pub seq: u64,
    /// The actuation offset γ (s).
    pub gamma_s: f64,
    /// When the instant is due, from the run's start (s).
    pub planned_time_s: f64,
}

/// `/plant/state`: what the plant published at one instant.
#[derive(Debug, Clone, PartialEq, Encode)]
pub struct PlantState {
    pub seq: u64,
    pub t_sim: f64,
    pub reward: f64,
    pub terminated: bool,
    pub deadline_miss: bool,
    pub observation: Packed,
    /// Absent before the first hop.
    pub hop_latency_us: Option<f64>,
    /// Absent where no action arrived.
    pub actuation_error_us: Option<f64>,
    pub publish_lateness_us: f64,
}

/// `/adversary/observation`: the normalized observation the controller was given, and δ.
#[derive(Debug, Clone, PartialEq, Encode)]
pub struct Observation {
    pub seq: u64,
    pub z: Packed,
    pub delta: Packed,
    pub delta_inf_norm: f64,
}

/// `/controller/action`: the controller's action and how long it took.
#[derive(Debug, Clone, PartialEq, Encode)]
pub struct Action {
    pub seq: u64,
    pub action: Packed,
    pub compute_latency_us: f64,
}

/// `/timing`: when an action was planned to apply and when it did.
#[derive(Debug, Clone, PartialEq, Encode)]
pub struct Timing {
    pub seq: u64,
    pub planned_instant_s: f64,
    /// Absent where the action never arrived.
    pub actual_instant_s: Option<f64>,
}
