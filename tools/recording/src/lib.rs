//! Recordings of a Zero-One real-time run for Foxglove. A recorder joins the run's bus as a
//! fourth participant and logs everything it hears — requests, plant states, perturbed
//! observations, actions, actuation timing, the robot's body poses and its look — into one
//! Foxglove SDK context, whose sinks are the MCAP file (protobuf messages in zstd chunks) and,
//! when asked, the SDK's live WebSocket server. Every schema is derived from a Rust type: the
//! `foxglove.*` messages are the SDK's own, the `zo.*` ones the structs in [`messages`].
//!
//! `recorder` runs the loop, `scene` draws the plant, `live` parses the server's address,
//! `recover` turns what a killed run left into an indexed recording, `disk` writes the file
//! from a thread of its own, `trace` reads a recording's actuation errors back.

pub mod disk;
pub mod live;
pub mod messages;
mod packed;
pub mod recorder;
pub mod recover;
pub mod scene;
pub mod trace;

pub use recorder::{Counts, RecordSpec, record};

/// The recording format, in the file's `zo.recording` metadata. 1: JSON messages with JSON
/// Schemas (the files written before this crate, which the readers still open); 2: protobuf.
pub const FORMAT: &str = "zo-recording/2";
