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
