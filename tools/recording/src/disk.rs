//! The recording's file, written by a thread of its own.
//!
//! The recorder drains the run's inboxes (4096 messages deep, about 4 s at 1 kHz) between
//! log calls, and a log call that closes a chunk writes it. On this VM a `write` can stall
//! for seconds when the kernel throttles a process with much dirty page cache (after a build,
//! or a long run): the inboxes then overflow and the recording loses a burst of every stream
//! (the 20 s soak lost 1990 of 20 000 requests in two gaps once). Here the recorder's writes
//! and seeks only queue the bytes; one thread performs them on the file in order, so a stall
//! costs memory (about 0.7 MB per second of stall at 1 kHz), not messages.
//!
//! The bytes are held until the writer flushes, which the MCAP writer does only with every
//! record whole (a flush closes the open chunk first), and go to the file in one write: a
//! killed run's `.part` ends at a record's end, never inside one, so every reader reads it to
//! its last complete chunk. A seek back into the held bytes (the chunk header the writer fills
//! in when the chunk closes) changes them in memory.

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
    /// The bytes written since the last flush, from file offset `held_from` on.
    held: Vec<u8>,
    held_from: u64,
}

impl std::fmt::Debug for QueuedFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QueuedFile").field("pos", &self.pos).field("len", &self.len).finish_non_exhaustive()
    }
}

/// Held bytes past which they are queued without waiting for a flush: memory stays bounded
/// for a writer that never flushes (the recorder flushes every second, ~0.5 MB at 1 kHz).
const HELD_MAX: usize = 64 << 20;

impl QueuedFile {
    pub fn new(file: File) -> io::Result<QueuedFile> {
        let (tx, rx) = channel();
        let thread = std::thread::Builder::new().name("zo-recording-disk".into()).spawn(move || perform(file, rx))?;
        Ok(QueuedFile { ops: Some(tx), thread: Some(thread), pos: 0, len: 0, held: Vec::new(), held_from: 0 })
    }

    fn send(&mut self, op: Op) -> io::Result<()> {
        let sent = self.ops.as_ref().is_some_and(|tx| tx.send(op).is_ok());
        if sent { Ok(()) } else { Err(self.failure()) }
    }

    /// Queues the held bytes as one write at their offset; holding starts again at `pos`.
    fn queue_held(&mut self) -> io::Result<()> {
        if !self.held.is_empty() {
            let bytes = std::mem::take(&mut self.held);
            self.send(Op::Seek(self.held_from))?;
            self.send(Op::Write(bytes))?;
        }
        self.held_from = self.pos;
        Ok(())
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
        self.queue_held()?;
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
        // `pos` lies within the held bytes or at their end (`seek` sees to it).
        let at = (self.pos - self.held_from) as usize;
        let overlap = buf.len().min(self.held.len() - at);
        self.held[at..at + overlap].copy_from_slice(&buf[..overlap]);
        self.held.extend_from_slice(&buf[overlap..]);
        self.pos += buf.len() as u64;
        self.len = self.len.max(self.pos);
        if self.held.len() >= HELD_MAX {
            self.queue_held()?;
        }
        Ok(buf.len())
    }

    /// Queues what is held as one write; it reaches the disk when the thread gets to it (a
    /// run killed before then loses it, as it would lose the page cache).
    fn flush(&mut self) -> io::Result<()> {
        self.queue_held()?;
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
        let held_to = self.held_from + self.held.len() as u64;
        if !(self.held_from..=held_to).contains(&target) {
            // Outside the held bytes (never, from the MCAP writer between flushes): they go
            // out first, and holding starts at the target.
            self.queue_held()?;
            self.held_from = target;
        }
        self.pos = target;
        Ok(target)
    }
}

impl Drop for QueuedFile {
    fn drop(&mut self) {
        let _ = self.queue_held();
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
                if round % 101 == 0 {
                    f.flush().unwrap();
                }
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

    /// A killed writer leaves what was flushed: nothing of what came after, not a part of it.
    #[test]
    fn only_flushed_bytes_reach_the_file_and_each_flush_in_one_write() {
        let dir = std::env::temp_dir().join(format!("zo-disk-held-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("held");
        let mut queued = QueuedFile::new(File::create(&path).unwrap()).unwrap();
        queued.write_all(&[1; 3000]).unwrap();
        queued.seek(SeekFrom::Start(10)).unwrap();
        queued.write_all(&[2; 5]).unwrap();
        queued.seek(SeekFrom::End(0)).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 0, "nothing before the flush");
        queued.flush().unwrap();
        queued.write_all(&[3; 100]).unwrap();
        let file = queued.close().unwrap();
        drop(file);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len(), 3100);
        assert_eq!((&bytes[8..17], bytes[2999], bytes[3000]), (&[1, 1, 2, 2, 2, 2, 2, 1, 1][..], 1, 3));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    trait WriteSeek: Write + Seek {}
    impl<T: Write + Seek> WriteSeek for T {}
}
