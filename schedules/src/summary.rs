//! A real-time run's summary: what the adversary process prints as its last line when a run
//! ends, and what `zo replay` and `zo live` read back, print and extend. One type, serialized
//! by one side and deserialized by the other, so a field renamed on one side is a compile
//! error, not a `NaN` in a report.

use serde::{Deserialize, Serialize};

/// Percentiles of a latency histogram, in µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub mean: f64,
}

/// The four hops of one instant (absent: no sample).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HopPercentiles {
    pub request: Option<Percentiles>,
    pub state: Option<Percentiles>,
    pub observation: Option<Percentiles>,
    pub action: Option<Percentiles>,
}

/// CPU time over wall time of each part of the loop (absent: not measured).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusyFraction {
    pub adversary_loop: f64,
    pub adversary_process: f64,
    pub plant: Option<f64>,
    pub controller: Option<f64>,
}

/// What an online run's planning did, per partition (the latest plan of each).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnlineReport {
    /// The budget the schedule's search ran at (each partition's is fitted below it).
    pub requested_budget: usize,
    pub budgets: Vec<usize>,
    pub search_ms: Vec<f64>,
    pub predicted_cost: Vec<f64>,
    /// Per partition: the refinement's budget and whether its plan replaced the first.
    pub refined: Vec<Option<(usize, bool)>>,
    pub unplanned_steps: usize,
}

/// What a thread's real-time tuning managed to apply.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThreadTuning {
    pub spin_us: f64,
    pub timer_slack_ns: Option<u64>,
    pub cpu: Option<usize>,
    pub fifo_priority: Option<i32>,
    /// Requests the kernel refused, with its reason.
    pub refused: Vec<String>,
}

/// The adversary process's report of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSummary {
    pub env: String,
    /// open-loop, closed-loop, online or learned.
    pub mode: String,
    pub speed: f64,
    pub wait: String,
    pub total_reward: f64,
    /// The schedule's own (offline) total.
    pub offline_reward: f64,
    pub bit_identical: bool,
    pub steps: usize,
    pub terminated: bool,
    pub deadline_misses: u64,
    /// Instants a timing attack moved earlier than an action could arrive.
    pub unreachable_instants: u64,
    pub publish_lateness_us: Option<Percentiles>,
    pub hop_latency_us: Option<Percentiles>,
    pub hops_us: HopPercentiles,
    pub chain_us: Option<Percentiles>,
    /// The controller's compute per action: the observation's arrival there → the action
    /// sent (absent in summaries from before it was measured).
    #[serde(default)]
    pub controller_compute_us: Option<Percentiles>,
    pub actuation_error_us: Option<Percentiles>,
    pub busy_fraction: BusyFraction,
    pub wall_s: f64,
    /// Online runs only.
    pub online: Option<OnlineReport>,
    pub tuning: ThreadTuning,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_summary_reads_back_as_written_and_unknown_fields_are_refused() {
        let p = Percentiles { p50: 1.0, p99: 2.0, p999: 3.0, max: 4.0, mean: 1.5 };
        let s = RunSummary {
            env: "Hopper-v4".into(),
            mode: "online".into(),
            speed: 1.0,
            wait: "poll".into(),
            total_reward: -1.25,
            offline_reward: -1.25,
            bit_identical: true,
            steps: 3,
            terminated: false,
            deadline_misses: 0,
            unreachable_instants: 1,
            publish_lateness_us: Some(p),
            hop_latency_us: None,
            hops_us: HopPercentiles { request: Some(p), state: None, observation: None, action: None },
            chain_us: None,
            controller_compute_us: Some(p),
            actuation_error_us: Some(p),
            busy_fraction: BusyFraction {
                adversary_loop: 0.1,
                adversary_process: 0.2,
                plant: None,
                controller: Some(0.3),
            },
            wall_s: 0.5,
            online: Some(OnlineReport {
                requested_budget: 10,
                budgets: vec![4],
                refined: vec![Some((2, true))],
                ..Default::default()
            }),
            tuning: ThreadTuning::default(),
        };
        let text = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<RunSummary>(&text).unwrap(), s);
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["extra"] = serde_json::json!(1);
        assert!(serde_json::from_value::<RunSummary>(v).is_err());
    }
}
