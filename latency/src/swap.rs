//! A run's hot swap as its reports state it: at which tick, from which
//! controller to which, and how many ticks it missed. One line, the same
//! in the run's header, `latency.md` and the CI job summary; `latency.json`
//! keeps the figures under `hot_swap`.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::recorder::{Late, Lateness};

/// What a run's hot swap did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HotSwap {
    /// The first tick flown by the new controller.
    pub tick: u64,
    /// When, as configured \[s\] (`swap.at_s`).
    pub at_s: f64,
    /// The controller flown before (its config name or command).
    pub from: String,
    /// The controller flown from `tick` on.
    pub to: String,
    /// Whether the run reached `tick` (a run that stopped earlier never swapped).
    pub reached: bool,
    /// Ticks flown before the run ended (where it stopped, if not `reached`).
    pub ticks_flown: u64,
    /// Real time: the ticks within [`HotSwap::window_ticks`] of `tick`
    /// whose command came after their period (deadline misses). Lockstep
    /// and in process: 0, every tick waits for its command.
    pub ticks_missed: u64,
    /// Real time: the half-width of the window the misses are counted in
    /// \[ticks\] (the stand-by controller's start ahead of its tick); 0 otherwise.
    pub window_ticks: u64,
    /// Whether late ticks beyond the recorder's list went uncounted, so that
    /// `ticks_missed` is a lower bound.
    pub at_least: bool,
}

impl HotSwap {
    /// A swap to `to` at `tick` (`at_s` \[s\] as configured) of a flight of
    /// `from` that flew `ticks_flown` ticks; no tick missed (yet: see
    /// [`HotSwap::count_misses`]).
    pub fn new(tick: u64, at_s: f64, from: String, to: String, ticks_flown: u64) -> Self {
        HotSwap {
            tick,
            at_s,
            from,
            to,
            reached: ticks_flown > tick,
            ticks_flown,
            ticks_missed: 0,
            window_ticks: 0,
            at_least: false,
        }
    }

    /// Count the deadline misses among `late` within `window_ticks` of the
    /// swap tick (`at_least` when the list of late ticks was full).
    pub fn count_misses(&mut self, late: &[Late], window_ticks: u64, list_full: bool) {
        let (lo, hi) = (
            self.tick.saturating_sub(window_ticks),
            self.tick + window_ticks,
        );
        self.window_ticks = window_ticks;
        self.ticks_missed = late
            .iter()
            .filter(|l| l.kind == Lateness::DeadlineMiss && (lo..=hi).contains(&l.tick))
            .count() as u64;
        self.at_least = list_full;
    }
}

impl fmt::Display for HotSwap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "hot swap at tick {} ({} s): {} to {}",
            self.tick, self.at_s, self.from, self.to
        )?;
        if !self.reached {
            return write!(
                f,
                ", not reached (the run stopped at tick {})",
                self.ticks_flown
            );
        }
        let at_least = if self.at_least { "at least " } else { "" };
        let n = self.ticks_missed;
        let ticks = if n == 1 { "tick" } else { "ticks" };
        write!(f, ", {at_least}{n} {ticks} missed")?;
        if self.window_ticks > 0 {
            write!(
                f,
                " (deadline misses within {} ticks of it)",
                self.window_ticks
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn swap() -> HotSwap {
        HotSwap::new(2000, 2.0, "nsmc".into(), "pid".into(), 4000)
    }

    #[test]
    fn the_line_names_tick_controllers_and_misses() {
        assert_eq!(
            swap().to_string(),
            "hot swap at tick 2000 (2 s): nsmc to pid, 0 ticks missed"
        );
        let late = |tick, kind| Late {
            tick,
            kind,
            ..Late::default()
        };
        let mut s = swap();
        s.count_misses(
            &[
                late(1799, Lateness::DeadlineMiss),
                late(1800, Lateness::DeadlineMiss),
                late(2001, Lateness::LateStart),
                late(2200, Lateness::DeadlineMiss),
                late(2201, Lateness::DeadlineMiss),
            ],
            200,
            false,
        );
        assert_eq!(s.ticks_missed, 2);
        assert_eq!(
            s.to_string(),
            "hot swap at tick 2000 (2 s): nsmc to pid, 2 ticks missed (deadline misses within 200 ticks of it)"
        );
        s.count_misses(&[late(2000, Lateness::DeadlineMiss)], 200, true);
        assert!(s.to_string().contains("at least 1 tick missed"), "{s}");
        let stopped = HotSwap::new(2000, 2.0, "nsmc".into(), "pid".into(), 1234);
        assert!(!stopped.reached);
        assert_eq!(
            stopped.to_string(),
            "hot swap at tick 2000 (2 s): nsmc to pid, not reached (the run stopped at tick 1234)"
        );
    }
}
