//! Writing results: to stdout, where a closed pipe (`zo eval … | head`) ends the program
//! quietly, as command-line tools do, instead of panicking inside `println!`; and to files,
//! whose paths every command checks before it starts the work.

use std::io::Write;
use std::path::Path;

use crate::failure::{CmdResult, bad_input};

pub fn line(args: std::fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{args}").and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("zo: error: cannot write to stdout: {e}");
        std::process::exit(1);
    }
}

/// `println!` that survives a closed pipe.
macro_rules! say {
    ($($t:tt)*) => { $crate::output::line(format_args!($($t)*)) };
}
pub(crate) use say;

/// Refuses an output path that cannot be written before hours of work start, without
/// touching the final path itself (every command that writes a file calls it first).
/// An output folder, created if missing and checked writable, or bad input naming the flag:
/// every command that writes a folder refuses an unwritable one (exit 2) before any work.
pub fn prepare_out_dir(flag: &str, dir: &Path) -> CmdResult {
    if dir.exists() && !dir.is_dir() {
        return bad_input(format!("{flag} {}: exists and is not a folder", dir.display()));
    }
    if let Err(e) = std::fs::create_dir_all(dir) {
        return bad_input(format!("{flag} {}: cannot create the folder: {e}", dir.display()));
    }
    check_writable(flag, &dir.join(".probe"))
}

pub fn check_writable(flag: &str, path: &Path) -> CmdResult {
    if path.is_dir() {
        return bad_input(format!("{flag} {}: is a directory", path.display()));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let probe = dir.join(format!(".zo-write-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => bad_input(format!("{flag} {}: cannot write in {}: {e}", path.display(), dir.display())),
    }
}
