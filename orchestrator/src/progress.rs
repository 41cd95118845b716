//! A progress bar on standard error for long runs (`compare`, `launch`,
//! `bench`, `sweep`). It is drawn only when standard error is a terminal;
//! otherwise (CI, pipes, tests) it prints nothing at all, except the
//! sweep's bar ([`Progress::with_rate`]), which then prints one plain line
//! every few seconds (done, rate, ETA), as batch logs expect.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar over `total` steps; silent when standard error is not a terminal.
pub struct Progress {
    bar: ProgressBar,
    /// Plain lines, when stderr is not a terminal and the bar asked for them.
    plain: Option<Mutex<Plain>>,
}

/// What the plain lines need: the label, the total, when the last line was printed.
struct Plain {
    label: String,
    total: u64,
    start: Instant,
    last: Instant,
    every: Duration,
    /// Steps done when this bar started (a resumed sweep), left out of the rate.
    base: Option<u64>,
}

impl Plain {
    /// `sweep: 120/1000 flights (12.0 %), 310.5 flights/s, eta 2m 50s`.
    fn line(&mut self, n: u64) -> String {
        let base = *self.base.get_or_insert(n);
        let secs = self.start.elapsed().as_secs_f64();
        let rate = (n - base.min(n)) as f64 / secs.max(1e-9);
        let left = self.total.saturating_sub(n);
        let eta = if rate > 0.0 {
            let s = (left as f64 / rate).round() as u64;
            format!("{}m {:02}s", s / 60, s % 60)
        } else {
            "unknown".into()
        };
        let pct = 100.0 * n as f64 / self.total.max(1) as f64;
        format!(
            "{}: {n}/{} flights ({pct:.1} %), {rate:.1} flights/s, eta {eta}",
            self.label, self.total
        )
    }
}

impl Progress {
    pub fn new(total: u64, label: &str) -> Progress {
        Self::with_template(
            total,
            label,
            "{msg} [{bar:40}] {pos}/{len} ({elapsed}, eta {eta})",
        )
    }

    /// A bar that also shows the steps per second (`sweep`: flights/s);
    /// without a terminal, a plain line every `every`.
    pub fn with_rate(total: u64, label: &str, every: Duration) -> Progress {
        let mut p = Self::with_template(
            total,
            label,
            "{msg} [{bar:40}] {pos}/{len} ({per_sec}, {elapsed}, eta {eta})",
        );
        if !std::io::stderr().is_terminal() {
            let now = Instant::now();
            p.plain = Some(Mutex::new(Plain {
                label: label.to_string(),
                total,
                start: now,
                last: now,
                every,
                base: None,
            }));
        }
        p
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
        Progress { bar, plain: None }
    }

    /// Set the number of steps done (the first call gives the steps done
    /// before this bar, e.g. by an earlier, interrupted sweep).
    pub fn set(&self, n: u64) {
        self.bar.set_position(n);
        if let Some(m) = &self.plain {
            if let Ok(mut p) = m.lock() {
                if p.base.is_none() {
                    p.base = Some(n);
                } else if p.last.elapsed() >= p.every {
                    p.last = Instant::now();
                    eprintln!("{}", p.line(n));
                }
            }
        }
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

    #[test]
    fn a_plain_line_gives_done_rate_and_eta() {
        let t0 = Instant::now() - Duration::from_secs(10);
        let mut p = Plain {
            label: "sweep".into(),
            total: 1000,
            start: t0,
            last: t0,
            every: Duration::from_secs(5),
            base: Some(100),
        };
        // 200 flights in 10 s since the start: 20 flights/s, 700 left: 35 s.
        let line = p.line(300);
        assert!(
            line.starts_with("sweep: 300/1000 flights (30.0 %), 20.0 flights/s, eta 0m 35s")
                || line.starts_with("sweep: 300/1000 flights (30.0 %), 19.9 flights/s, eta 0m 35s"),
            "{line}"
        );
        p.start = Instant::now();
        assert!(p.line(100).ends_with("eta unknown"), "no rate yet");
    }
}
