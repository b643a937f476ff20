//! `torch.save`'s zip archives, read with the `zip` crate (central directory, ZIP64, CRC-32
//! checked as each entry is read). torch stores its entries uncompressed, and the crate is
//! built without decompressors: a compressed entry is refused with a clear error.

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
        // The declared size bounds the allocation by what the file can hold.
        let declared = (entry.size() as usize).min(data.len());
        let mut body = Vec::with_capacity(declared);
        entry
            .read_to_end(&mut body)
            .map_err(|e| CheckpointError::Format(format!("ZIP entry {name} cannot be read: {e}")))?;
        out.push((name, body));
    }
    Ok(out)
}
