//! `--foxglove [HOST:PORT]`: a running replay served over Foxglove's WebSocket protocol by the
//! official Foxglove SDK's server, with the same topics, schemas and JSON messages as the
//! MCAP, so Foxglove connected to a run shows what the recording will hold. Loopback by
//! default; no TLS (the SDK's `websocket` feature only).

use std::collections::BTreeMap;
use std::sync::Arc;

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};

/// Where `--foxglove` serves when given no address: Foxglove's own default.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// `HOST:PORT` as the server's bind arguments (port 0: any free port).
pub fn parse_addr(addr: &str) -> Result<(String, u16), String> {
    let (host, port) = addr.rsplit_once(':').ok_or_else(|| format!("--foxglove {addr}: expected HOST:PORT"))?;
    let port = port.parse::<u16>().map_err(|_| format!("--foxglove {addr}: the port must be 0–65535"))?;
    if host.is_empty() {
        return Err(format!("--foxglove {addr}: no host (loopback is 127.0.0.1)"));
    }
    Ok((host.trim_start_matches('[').trim_end_matches(']').to_string(), port))
}

pub struct LiveView {
    /// The channels' context: dropping it would close them (the server keeps only a sink).
    _context: Arc<Context>,
    channels: BTreeMap<String, Arc<RawChannel>>,
    server: Option<WebSocketServerHandle>,
    port: u16,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView").field("port", &self.port).finish()
    }
}

impl LiveView {
    /// Starts the server on `addr` with one JSON channel per `(topic, schema name, JSON
    /// Schema)`, in a context of its own (nothing else logs to it). Call from a thread that
    /// is not inside a tokio runtime: the SDK runs its own.
    pub fn start(addr: &str, topics: &[(String, String, Vec<u8>)]) -> anyhow::Result<LiveView> {
        let (host, port) = parse_addr(addr).map_err(anyhow::Error::msg)?;
        let ctx = Context::new();
        let mut channels = BTreeMap::new();
        for (topic, name, schema) in topics {
            let channel = ChannelBuilder::new(topic.as_str())
                .context(&ctx)
                .message_encoding("json")
                .schema(Schema::new(name.as_str(), "jsonschema", schema.clone()))
                .build_raw()?;
            channels.insert(topic.clone(), channel);
        }
        let server = WebSocketServer::new().name("zo").context(&ctx).bind(host, port).start_blocking()?;
        let port = server.port();
        Ok(LiveView { _context: ctx, channels, server: Some(server), port })
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    /// Sends `message` (JSON bytes) on `topic` to every subscribed client.
    pub fn log(&self, topic: &str, message: &[u8], log_time_ns: u64) {
        if let Some(channel) = self.channels.get(topic) {
            channel.log_with_meta(message, PartialMetadata { log_time: Some(log_time_ns) });
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            // Clients see the server close rather than a dropped connection.
            let _ = server.stop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_or_name_the_problem() {
        assert_eq!(parse_addr("127.0.0.1:0").unwrap(), ("127.0.0.1".to_string(), 0));
        assert_eq!(parse_addr("[::1]:8765").unwrap(), ("::1".to_string(), 8765));
        for bad in ["localhost", ":1", "h:65536", "h:x"] {
            assert!(parse_addr(bad).unwrap_err().starts_with("--foxglove"), "{bad}");
        }
    }

    /// What protobuf (the SDK's encoding) would save over our JSON on the largest per-step
    /// message: one pose per body. A size comparison, printed for the README; no timing.
    #[test]
    fn transforms_as_protobuf_against_our_json() {
        use foxglove::Encode;
        use foxglove::messages::{FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3};
        let bodies = ["torso", "thigh", "leg", "foot"]; // Hopper's
        let (x, q) = ([0.123456789012345, -0.0012345678901, 1.2345678901234], [0.99987654321, 0.0, 0.01571234567, 0.0]);
        let json: Vec<serde_json::Value> = bodies
            .iter()
            .map(|b| {
                serde_json::json!({
                    "timestamp": {"sec": 1_797_320_006u64, "nsec": 156_123_456u64}, "parent_frame_id": "world",
                    "child_frame_id": b, "translation": {"x": x[0], "y": x[1], "z": x[2]},
                    "rotation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]},
                })
            })
            .collect();
        let json = serde_json::json!({ "transforms": json }).to_string();
        let proto = FrameTransforms {
            transforms: bodies
                .iter()
                .map(|b| FrameTransform {
                    timestamp: Some(Timestamp::new(1_797_320_006, 156_123_456)),
                    parent_frame_id: "world".into(),
                    child_frame_id: (*b).into(),
                    translation: Some(Vector3 { x: x[0], y: x[1], z: x[2] }),
                    rotation: Some(Quaternion { x: q[1], y: q[2], z: q[3], w: q[0] }),
                })
                .collect(),
        };
        let mut buf = Vec::new();
        proto.encode(&mut buf).unwrap();
        println!("Hopper transforms: JSON {} bytes, protobuf {} bytes", json.len(), buf.len());
        assert!(buf.len() < json.len());
    }
}
