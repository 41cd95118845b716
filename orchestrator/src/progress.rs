//! A progress bar on standard error for long runs (`compare`, `launch`,
//! `bench`). It is drawn only when standard error is a terminal; otherwise
//! (CI, pipes, tests) it prints nothing at all.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar over `total` steps; silent when standard error is not a terminal.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    pub fn new(total: u64, label: &str) -> Progress {
        Self::with_template(
            total,
            label,
            "{msg} [{bar:40}] {pos}/{len} ({elapsed}, eta {eta})",
        )
    }

    /// A bar that also shows the steps per second (`sweep`: flights/s).
    pub fn with_rate(total: u64, label: &str) -> Progress {
        Self::with_template(
            total,
            label,
            "{msg} [{bar:40}] {pos}/{len} ({per_sec}, {elapsed}, eta {eta})",
        )
    }

    fn with_template(total: u64, label: &str, template: &str) -> Progress {
        let bar = if std::io::stderr().is_terminal() {
            let b = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            if let Ok(style) = ProgressStyle::with_template(template) {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_message(label.to_string());
            b
        } else {
            ProgressBar::hidden()
        };
        Progress { bar }
    }

    /// Set the number of steps done.
    pub fn set(&self, n: u64) {
        self.bar.set_position(n);
    }

    /// Replace the label (e.g. with what runs now).
    pub fn set_label(&self, label: &str) {
        self.bar.set_message(label.to_string());
    }

    /// Take the bar off the terminal.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hidden_bar_accepts_every_call() {
        // Under `cargo test` stderr is usually captured (not a terminal): the bar is hidden.
        let p = Progress::new(3, "test");
        for i in 0..=3 {
            p.set(i);
        }
        p.set_label("done");
        p.finish();
    }
}
