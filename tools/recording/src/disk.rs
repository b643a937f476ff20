//! The recording's file, written by a thread of its own.
//!
//! The recorder drains the run's inboxes (4096 messages deep, about 4 s at 1 kHz) between
//! log calls, and a log call that closes a chunk writes it. On this VM a `write` can stall
//! for seconds when the kernel throttles a process with much dirty page cache (after a build,
//! or a long run): the inboxes then overflow and the recording loses a burst of every stream
//! (the 20 s soak lost 1990 of 20 000 requests in two gaps once). Here the recorder's writes
//! and seeks only queue the bytes; one thread performs them on the file in order, so a stall
//! costs memory (about 0.7 MB per second of stall at 1 kHz), not messages.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

enum Op {
    Write(Vec<u8>),
    Seek(u64),
    Flush,
}

/// A `Write + Seek` file whose operations a background thread performs, in order. Positions
/// are tracked here, so `seek` and `stream_position` never wait for the disk; the first I/O
/// error the thread meets is returned by the next call, and by [`QueuedFile::close`].
pub struct QueuedFile {
    ops: Option<Sender<Op>>,
    thread: Option<JoinHandle<io::Result<File>>>,
    pos: u64,
    len: u64,
    /// Bytes gathered before they are queued (fewer, larger messages to the thread).
    pending: Vec<u8>,
}

impl std::fmt::Debug for QueuedFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QueuedFile").field("pos", &self.pos).field("len", &self.len).finish_non_exhaustive()
    }
}

/// Bytes gathered before a write is queued.
const BATCH: usize = 256 * 1024;

impl QueuedFile {
    pub fn new(file: File) -> io::Result<QueuedFile> {
        let (tx, rx) = channel();
        let thread = std::thread::Builder::new().name("zo-recording-disk".into()).spawn(move || perform(file, rx))?;
        Ok(QueuedFile { ops: Some(tx), thread: Some(thread), pos: 0, len: 0, pending: Vec::with_capacity(BATCH) })
    }

    fn send(&mut self, op: Op) -> io::Result<()> {
        let sent = self.ops.as_ref().is_some_and(|tx| tx.send(op).is_ok());
        if sent { Ok(()) } else { Err(self.failure()) }
    }

    fn queue_pending(&mut self) -> io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let bytes = std::mem::replace(&mut self.pending, Vec::with_capacity(BATCH));
        self.send(Op::Write(bytes))
    }

    /// The thread's error, once it has stopped.
    fn failure(&mut self) -> io::Error {
        self.ops = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => io::Error::other("the recording's disk thread panicked"),
            _ => io::Error::other("the recording's disk thread has stopped"),
        }
    }

    /// Waits for every queued operation to reach the file and returns it, flushed.
    pub fn close(mut self) -> io::Result<File> {
        self.queue_pending()?;
        self.send(Op::Flush)?;
        self.ops = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(io::Error::other("the recording's disk thread panicked")),
            None => Err(io::Error::other("the recording's disk thread has stopped")),
        }
    }
}

fn perform(mut file: File, ops: Receiver<Op>) -> io::Result<File> {
    for op in ops {
        match op {
            Op::Write(bytes) => file.write_all(&bytes)?,
            Op::Seek(to) => {
                file.seek(SeekFrom::Start(to))?;
            }
            Op::Flush => file.flush()?,
        }
    }
    Ok(file)
}

impl Write for QueuedFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.pending.extend_from_slice(buf);
        self.pos += buf.len() as u64;
        self.len = self.len.max(self.pos);
        if self.pending.len() >= BATCH {
            self.queue_pending()?;
        }
        Ok(buf.len())
    }

    /// Queues what is gathered; it reaches the disk when the thread gets to it (a run
    /// killed before then loses it, as it would lose the page cache).
    fn flush(&mut self) -> io::Result<()> {
        self.queue_pending()?;
        self.send(Op::Flush)
    }
}

impl Seek for QueuedFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let target = match to {
            SeekFrom::Start(n) => Some(n),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
            SeekFrom::End(d) => self.len.checked_add_signed(d),
        };
        let Some(target) = target else {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "seek before the file's start"));
        };
        if target != self.pos {
            self.queue_pending()?;
            self.send(Op::Seek(target))?;
            self.pos = target;
        }
        Ok(target)
    }
}

impl Drop for QueuedFile {
    fn drop(&mut self) {
        let _ = self.queue_pending();
        self.ops = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_seeks_land_in_order_as_a_plain_file_would() {
        let dir = std::env::temp_dir().join(format!("zo-disk-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (a, b) = (dir.join("queued"), dir.join("plain"));
        let mut queued = QueuedFile::new(File::create(&a).unwrap()).unwrap();
        let mut plain = File::create(&b).unwrap();
        let mut state = 7u64;
        for round in 0..2000u64 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let len = (state >> 40) as usize % 5000;
            let bytes: Vec<u8> = (0..len).map(|i| (i as u64 ^ round) as u8).collect();
            for f in [&mut queued as &mut dyn WriteSeek, &mut plain] {
                f.write_all(&bytes).unwrap();
                if round % 37 == 0 {
                    let end = f.stream_position().unwrap();
                    f.seek(SeekFrom::Start(end / 2)).unwrap();
                    f.write_all(b"patched").unwrap();
                    f.seek(SeekFrom::End(0)).unwrap();
                }
            }
        }
        assert_eq!(queued.stream_position().unwrap(), plain.stream_position().unwrap());
        queued.close().unwrap();
        drop(plain);
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    trait WriteSeek: Write + Seek {}
    impl<T: Write + Seek> WriteSeek for T {}
}
