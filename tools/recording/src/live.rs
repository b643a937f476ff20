//! The live view's address and server: the SDK's WebSocket server on the recorder's
//! context, so Foxglove connected to a run sees the very messages the MCAP holds. The server
//! speaks the SDK's `foxglove.sdk.v1` subprotocol (and `foxglove.sdk.v1.1`), which Foxglove's
//! app connects with; loopback by default, no TLS.

use std::sync::Arc;

use foxglove::{Context, WebSocketServer, WebSocketServerHandle};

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

/// The running server. Stopping it (or dropping it) waits until every client has been sent
/// its close frame.
pub struct LiveServer {
    server: Option<WebSocketServerHandle>,
    port: u16,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer").field("port", &self.port).finish()
    }
}

impl LiveServer {
    /// Serves `ctx`'s channels on `addr`. Call from a thread outside any tokio runtime: the
    /// SDK runs its own.
    pub fn start(ctx: &Arc<Context>, addr: &str) -> anyhow::Result<LiveServer> {
        let (host, port) = parse_addr(addr).map_err(anyhow::Error::msg)?;
        let server = WebSocketServer::new().name("zo").context(ctx).bind(host, port).start_blocking()?;
        let port = server.port();
        Ok(LiveServer { server: Some(server), port })
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    /// Closes every connection with a close frame and waits for the server to end.
    pub fn stop(&mut self) {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.stop();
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
}
