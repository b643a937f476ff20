//! Progress for long runs (indicatif), on stderr, drawn only when stderr is a terminal
//! and the output is not `--json`; lines printed through [`Progress::line`] appear above
//! the bar (or alone when there is none).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress bar that may be hidden.
#[derive(Debug)]
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar of `len` units; `show` false (or stderr not a terminal) draws nothing.
    pub fn new(len: u64, template: &str, show: bool) -> Progress {
        let show = show && std::io::IsTerminal::is_terminal(&std::io::stderr());
        let bar = if show {
            ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr_with_hz(5))
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(ProgressStyle::with_template(template).expect("a valid progress template").progress_chars("#>-"));
        Progress { bar }
    }

    pub fn set(&self, position: u64, message: String) {
        self.bar.set_position(position);
        self.bar.set_message(message);
    }

    /// Prints `text` on stderr above the bar (always, bar or not).
    pub fn line(&self, text: &str) {
        self.bar.suspend(|| eprintln!("{text}"));
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
