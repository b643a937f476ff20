//! A recording's measured actuation errors, in step order: the lateness trace a real run
//! produced, for the measured-jitter threat (`zo eval --attack measured-jitter:RUN.mcap`).

use std::path::Path;

use prost::Message;

/// The one field of `/plant/state` ([`crate::messages::PlantState`]) a trace needs; its
/// tag is the struct's field order, as the SDK's derive numbers them (checked by a test
/// against the derive's own encoding).
#[derive(Clone, PartialEq, prost::Message)]
struct StateTiming {
    #[prost(uint64, tag = "1")]
    seq: u64,
    #[prost(double, optional, tag = "8")]
    actuation_error_us: Option<f64>,
}

/// Every step's actuation error (µs) in seq order, steps where no action arrived left out;
/// an error naming what is wrong for a file that is not a readable recording.
pub fn actuation_errors_us(path: &Path) -> anyhow::Result<Vec<f64>> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("cannot read: {e}"))?;
    actuation_errors_in(&bytes)
}

pub fn actuation_errors_in(bytes: &[u8]) -> anyhow::Result<Vec<f64>> {
    let mut steps: Vec<(u64, f64)> = vec![];
    let mut saw_topic = false;
    for message in mcap::MessageStream::new(bytes).map_err(|e| anyhow::anyhow!("not an MCAP recording: {e}"))? {
        let message = message.map_err(|e| anyhow::anyhow!("the recording does not read to its end: {e}"))?;
        if message.channel.topic != "/plant/state" {
            continue;
        }
        saw_topic = true;
        if message.channel.message_encoding != "protobuf" {
            anyhow::bail!(
                "/plant/state is {}-encoded (a recording older than zo-recording/2): record the run again",
                message.channel.message_encoding
            );
        }
        let state = StateTiming::decode(&message.data[..])
            .map_err(|e| anyhow::anyhow!("a /plant/state message does not decode: {e}"))?;
        if let Some(us) = state.actuation_error_us {
            steps.push((state.seq, us));
        }
    }
    if !saw_topic {
        anyhow::bail!("no /plant/state topic: not a zo recording");
    }
    steps.sort_by_key(|s| s.0);
    Ok(steps.into_iter().map(|s| s.1).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::PlantState;
    use foxglove::Encode;

    #[test]
    fn the_tags_match_the_sdks_encoding_of_the_state() {
        let state = PlantState {
            seq: 42,
            t_sim: 0.5,
            reward: 1.25,
            terminated: false,
            deadline_miss: true,
            observation: crate::messages::Packed(vec![1.0, -2.0, 3.5]),
            hop_latency_us: Some(7.0),
            actuation_error_us: Some(123.5),
            publish_lateness_us: 9.0,
        };
        let mut buf = vec![];
        state.encode(&mut buf).unwrap();
        let read = StateTiming::decode(&buf[..]).unwrap();
        assert_eq!((read.seq, read.actuation_error_us), (42, Some(123.5)));
        let mut none = vec![];
        PlantState { actuation_error_us: None, ..state }.encode(&mut none).unwrap();
        assert_eq!(StateTiming::decode(&none[..]).unwrap().actuation_error_us, None);
    }
}
