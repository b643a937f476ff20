//! An indexed recording from what a killed run left behind (`zo recover`).
//!
//! A run that dies before it finishes (SIGKILL, a power cut, the OOM killer) leaves
//! `OUT.mcap.part`: the header, the metadata and every chunk closed so far, then perhaps half
//! a chunk, and no summary. Foxglove and the indexed readers open nothing without the summary,
//! and the streaming readers stop with an error at the torn end. This reads the file record by
//! record up to the last complete one, unpacks every complete chunk (a torn chunk is dropped
//! whole, never half), and writes a new file with the same schemas, channels (same ids),
//! messages (same sequence numbers and times), metadata and attachments, in zstd chunks, with
//! its summary and indexes: what the run would have written had it stopped cleanly there.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// What was recovered, and where reading stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    pub out: PathBuf,
    pub messages: u64,
    /// Messages per topic.
    pub per_topic: BTreeMap<String, u64>,
    pub chunks: u64,
    pub metadata: usize,
    pub attachments: usize,
    /// Bytes after the last complete record (a torn chunk or record), not recovered.
    pub lost_bytes: u64,
    /// Why reading stopped before the file's end (None: it read to the end).
    pub stopped: Option<String>,
    /// The file already had its summary: it was finished, and is rewritten unchanged in content.
    pub was_finished: bool,
}

/// Why nothing was recovered.
#[derive(Debug)]
pub enum RecoverError {
    /// The input is not a recording that can be recovered (or `out` exists).
    BadInput(anyhow::Error),
    /// Reading or writing failed.
    Failed(anyhow::Error),
}

/// Reads `part` and writes the recovered recording to `out` (through a temporary file beside
/// it, renamed into place: never half a file; an existing `out` is refused).
pub fn recover(part: &Path, out: &Path) -> Result<Recovered, RecoverError> {
    let bad = |m: String| RecoverError::BadInput(anyhow::anyhow!(m));
    if out.exists() {
        return Err(bad(format!("{} exists; give another OUT (nothing is overwritten)", out.display())));
    }
    let bytes = std::fs::read(part).map_err(|e| bad(format!("cannot read {}: {e}", part.display())))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(bad(format!("{} is not an MCAP file (it does not start with MCAP's magic bytes)", part.display())));
    }
    let records = complete_records(&bytes);
    if !records.records.iter().any(|r| matches!(r, Record::Header(_))) {
        return Err(bad(format!("{} holds no complete MCAP record after its magic", part.display())));
    }
    let tmp = temp_beside(out);
    let written = write(&records, &tmp).and_then(|mut r| {
        r.out = out.to_path_buf();
        std::fs::rename(&tmp, out).with_context(|| format!("cannot rename {} to {}", tmp.display(), out.display()))?;
        Ok(r)
    });
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(RecoverError::Failed)
}

/// The file's top-level records up to the first that cannot be read whole.
struct Read<'a> {
    records: Vec<Record<'a>>,
    lost_bytes: u64,
    stopped: Option<String>,
}

fn complete_records(bytes: &[u8]) -> Read<'static> {
    let options = LinearReaderOptions::default()
        .with_skip_end_magic(true)
        .with_emit_chunks(true)
        .with_record_length_limit(bytes.len());
    let mut reader = LinearReader::new_with_options(options);
    let (mut fed, mut records, mut stopped) = (0usize, vec![], None);
    // Bytes of the records returned so far, magic included: what a torn end loses is the rest.
    let mut kept = mcap::MAGIC.len() as u64;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(bytes.len() - fed);
                reader.insert(n).copy_from_slice(&bytes[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                // opcode (1) + length (8) + body.
                let size = 9 + data.len() as u64;
                match mcap::parse_record(opcode, data) {
                    Ok(r) => {
                        kept += size;
                        records.push(r.into_owned());
                    }
                    Err(e) => {
                        stopped = Some(format!("a record that does not parse ({e})"));
                        break;
                    }
                }
            }
            Err(e) => {
                stopped = Some(format!("the file ends inside a record the run had begun: {e}"));
                break;
            }
        }
    }
    let ended = records.iter().any(|r| matches!(r, Record::Footer(_)));
    if ended {
        stopped = None;
    }
    let lost_bytes = if ended { 0 } else { (bytes.len() as u64).saturating_sub(kept) };
    Read { records, lost_bytes, stopped }
}

fn write(read: &Read, path: &Path) -> anyhow::Result<Recovered> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let profile = read
        .records
        .iter()
        .find_map(|r| match r {
            Record::Header(h) => Some(h.profile.clone()),
            _ => None,
        })
        .unwrap_or_default();
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile(profile)
        .library(format!("zo recover {}", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))?;
    let mut out = Recovered {
        out: path.to_path_buf(),
        messages: 0,
        per_topic: BTreeMap::new(),
        chunks: 0,
        metadata: 0,
        attachments: 0,
        lost_bytes: read.lost_bytes,
        stopped: read.stopped.clone(),
        was_finished: read.records.iter().any(|r| matches!(r, Record::Footer(_))),
    };
    let mut sink = Sink { writer: &mut writer, schemas: BTreeSet::new(), topics: BTreeMap::new() };
    for record in &read.records {
        match record {
            Record::Chunk { header, data } => {
                // A chunk that does not unpack whole is dropped whole, and reading ends there.
                let inner: Result<Vec<Record>, _> = mcap::read::ChunkReader::new(header.clone(), data)?.collect();
                match inner {
                    Ok(inner) => {
                        for r in &inner {
                            sink.put(r, &mut out)?;
                        }
                        out.chunks += 1;
                    }
                    Err(e) => {
                        out.stopped = Some(format!("a chunk that does not unpack ({e})"));
                        break;
                    }
                }
            }
            other => sink.put(other, &mut out)?,
        }
    }
    writer.finish()?;
    let mut file = writer.into_inner();
    file.flush()?;
    file.get_ref().sync_all().with_context(|| format!("cannot sync {}", path.display()))?;
    Ok(out)
}

/// The new file's writer, and what it has been given.
struct Sink<'w, W: Write + std::io::Seek> {
    writer: &'w mut mcap::Writer<W>,
    schemas: BTreeSet<u16>,
    topics: BTreeMap<u16, String>,
}

impl<W: Write + std::io::Seek> Sink<'_, W> {
    fn put(&mut self, record: &Record, out: &mut Recovered) -> anyhow::Result<()> {
        match record {
            Record::Schema { header, data } if self.schemas.insert(header.id) => {
                self.writer.add_schema_with_id(header.id, &header.name, &header.encoding, data)?;
            }
            Record::Channel(c) if !self.topics.contains_key(&c.id) => {
                self.writer.add_channel_with_id(c.id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata)?;
                self.topics.insert(c.id, c.topic.clone());
            }
            Record::Message { header, data } => {
                let Some(topic) = self.topics.get(&header.channel_id) else {
                    bail!("message {} on channel {} before the channel's record", header.sequence, header.channel_id);
                };
                *out.per_topic.entry(topic.clone()).or_default() += 1;
                self.writer.write_to_known_channel(header, data)?;
                out.messages += 1;
            }
            Record::Metadata(m) => {
                self.writer.write_metadata(m)?;
                out.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                self.writer.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name.clone(),
                    media_type: header.media_type.clone(),
                    data: std::borrow::Cow::Borrowed(data),
                })?;
                out.attachments += 1;
            }
            // The summary, indexes and statistics are written anew.
            _ => {}
        }
        Ok(())
    }
}

fn temp_beside(out: &Path) -> PathBuf {
    let name = out.file_name().map_or("recovered".into(), |n| n.to_string_lossy().into_owned());
    out.with_file_name(format!(".{name}.recovering-{}", std::process::id()))
}

/// The recording a `.part` file was to become: `RUN.mcap.part` → `RUN.mcap`.
pub fn default_out(part: &Path) -> Option<PathBuf> {
    let name = part.file_name()?.to_str()?;
    name.strip_suffix(".part").filter(|s| !s.is_empty()).map(|s| part.with_file_name(s))
}
