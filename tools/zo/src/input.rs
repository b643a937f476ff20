//! Reading the user's JSON files with errors that name the file and the field.

use std::path::Path;

use serde::de::DeserializeOwned;

use crate::failure::{CmdResult, Failure};

/// Parses `path` as `T`. Syntax errors give line and column; NaN/Infinity (which JSON
/// cannot spell, though Python's json module writes them) get a hint.
pub fn read_json<T: DeserializeOwned>(path: &Path, what: &str) -> CmdResult<T> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Failure::BadInput(anyhow::anyhow!("cannot read {what} file {}: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| {
        let hint = if ["NaN", "Infinity"].iter().any(|t| text.contains(t)) {
            " (JSON has no NaN or Infinity: every entry must be a finite number)"
        } else {
            ""
        };
        Failure::BadInput(anyhow::anyhow!("{}: not a valid {what} file: {e}{hint}", path.display()))
    })
}

/// Prefixes a validation error with the file it came from.
pub fn in_file(path: &Path, e: impl std::fmt::Display) -> Failure {
    Failure::BadInput(anyhow::anyhow!("{}: {e}", path.display()))
}
