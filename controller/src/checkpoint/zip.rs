//! Just enough of ZIP to read `torch.save`'s archives: stored (uncompressed) entries
//! located through the central directory (torch writes data descriptors, so the local
//! headers carry no sizes).

use super::CheckpointError;

fn bad(msg: impl Into<String>) -> CheckpointError {
    CheckpointError::Format(msg.into())
}

fn u16_at(d: &[u8], at: usize) -> Result<u16, CheckpointError> {
    d.get(at..at + 2).map(|b| u16::from_le_bytes(b.try_into().unwrap())).ok_or_else(|| bad("zip truncated"))
}
fn u32_at(d: &[u8], at: usize) -> Result<u32, CheckpointError> {
    d.get(at..at + 4).map(|b| u32::from_le_bytes(b.try_into().unwrap())).ok_or_else(|| bad("zip truncated"))
}

/// (name, contents) of every entry.
pub fn entries(data: &[u8]) -> Result<Vec<(String, &[u8])>, CheckpointError> {
    // The end-of-central-directory record sits in the last 64 KiB + 22 bytes.
    let floor = data.len().saturating_sub(22 + 65535);
    let eocd = (floor..data.len().saturating_sub(21))
        .rev()
        .find(|&i| data[i..i + 4] == [0x50, 0x4b, 0x05, 0x06])
        .ok_or_else(|| bad("no ZIP end-of-central-directory record"))?;
    let count = u16_at(data, eocd + 10)? as usize;
    let mut at = u32_at(data, eocd + 16)? as usize;
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        if u32_at(data, at)? != 0x0201_4b50 {
            return Err(bad("bad ZIP central directory entry"));
        }
        let method = u16_at(data, at + 10)?;
        let size = u32_at(data, at + 20)? as usize;
        let name_len = u16_at(data, at + 28)? as usize;
        let extra_len = u16_at(data, at + 30)? as usize;
        let comment_len = u16_at(data, at + 32)? as usize;
        let local = u32_at(data, at + 42)? as usize;
        let name = String::from_utf8_lossy(data.get(at + 46..at + 46 + name_len).ok_or_else(|| bad("zip truncated"))?)
            .into_owned();
        if method != 0 {
            return Err(bad(format!(
                "ZIP entry {name} is compressed (method {method}); torch.save stores entries uncompressed"
            )));
        }
        if u32_at(data, local)? != 0x0403_4b50 {
            return Err(bad(format!("bad ZIP local header for {name}")));
        }
        let start = local + 30 + u16_at(data, local + 26)? as usize + u16_at(data, local + 28)? as usize;
        let body = data.get(start..start + size).ok_or_else(|| bad(format!("ZIP entry {name} runs past the file")))?;
        out.push((name, body));
        at += 46 + name_len + extra_len + comment_len;
    }
    Ok(out)
}
