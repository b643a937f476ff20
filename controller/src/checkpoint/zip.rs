//! `torch.save`'s zip archives and Stable-Baselines3's `model.save` zips, read with the `zip`
//! crate (central directory, ZIP64, CRC-32 checked as each entry is read). torch stores its
//! entries uncompressed; a zip repacked with deflate (which SB3 loads) is inflated too, and
//! never past the size its entry declares.

use std::io::{Cursor, Read};

use super::CheckpointError;

/// (name, contents) of every entry, each checked against its CRC-32.
pub fn entries(data: &[u8]) -> Result<Vec<(String, Vec<u8>)>, CheckpointError> {
    let bad = |e: zip::result::ZipError| CheckpointError::Format(format!("not a readable ZIP archive: {e}"));
    let mut archive = zip::ZipArchive::new(Cursor::new(data)).map_err(bad)?;
    let mut out = Vec::with_capacity(archive.len());
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).map_err(bad)?;
        let name = entry.name().to_string();
        // The declared size bounds the allocation (a stored entry's by what the file can hold)
        // and the read: an entry that inflates past it is refused, not followed.
        let declared = entry.size();
        let mut body = Vec::with_capacity((declared as usize).min(data.len()));
        (&mut entry)
            .take(declared.saturating_add(1))
            .read_to_end(&mut body)
            .map_err(|e| CheckpointError::Format(format!("ZIP entry {name} cannot be read: {e}")))?;
        if body.len() as u64 != declared {
            return Err(CheckpointError::Format(format!(
                "ZIP entry {name} holds {} bytes, not the {declared} it declares",
                body.len()
            )));
        }
        out.push((name, body));
    }
    Ok(out)
}
