//! `zo recover`: an indexed recording from a killed run's `.part` file.

use zo_recording::recover::{RecoverError, default_out, recover};

use crate::cli::RecoverArgs;
use crate::failure::{CmdResult, Failure, bad_input};
use crate::output::say;

pub fn run(args: RecoverArgs) -> CmdResult {
    let out = match args.out.clone().or_else(|| default_out(&args.part)) {
        Some(out) => out,
        None => {
            return bad_input(format!(
                "{}: give OUT (the default drops a `.part` suffix, and this name has none)",
                args.part.display()
            ));
        }
    };
    let r = recover(&args.part, &out).map_err(|e| match e {
        RecoverError::BadInput(e) => Failure::BadInput(e),
        RecoverError::Failed(e) => Failure::Runtime(e.context("recovery failed")),
    })?;
    if args.json {
        say!(
            "{}",
            serde_json::to_string(&crate::reports::RecoverReport {
                attachments: r.attachments,
                chunks: r.chunks,
                lost_bytes: r.lost_bytes,
                messages: r.messages,
                metadata: r.metadata,
                out: r.out.clone(),
                part: args.part.clone(),
                per_topic: r.per_topic.clone(),
                stopped: r.stopped.clone(),
                was_finished: r.was_finished,
            })
            .expect("a report serializes")
        );
    } else {
        say!(
            "{}: {} messages on {} topics from {} complete chunks, {} metadata records, {} attachments",
            r.out.display(),
            r.messages,
            r.per_topic.len(),
            r.chunks,
            r.metadata,
            r.attachments
        );
        match (&r.stopped, r.was_finished) {
            (_, true) => say!("  the file was already finished; its content is rewritten unchanged"),
            (Some(why), _) => say!("  {} bytes after the last complete record were dropped ({why})", r.lost_bytes),
            (None, _) => say!("  read to the end: nothing was torn"),
        }
    }
    Ok(())
}
