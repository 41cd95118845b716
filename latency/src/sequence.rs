//! Tick-sequence checks of each stream: losses, duplicates, reordering.

/// Checks a stream's tick numbers: losses, duplicates, reordering.
#[derive(Debug, Clone, Copy, Default)]
pub struct SequenceCheck {
    next: u64,
    started: bool,
}

/// What [`SequenceCheck::observe`] concluded about one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// The expected tick.
    InOrder,
    /// Ahead of the expected tick by this many (those are lost).
    Gap(u64),
    /// A tick seen before: the newest one again.
    Duplicate,
    /// An older tick than the newest seen.
    OutOfOrder,
}

impl SequenceCheck {
    /// A check that expects `tick` first.
    pub fn starting_at(tick: u64) -> Self {
        SequenceCheck {
            next: tick,
            started: true,
        }
    }

    /// Take tick `tick`: in order, ahead (a gap), a duplicate or out of order.
    pub fn observe(&mut self, tick: u64) -> Seen {
        if !self.started {
            self.started = true;
            self.next = tick + 1;
            return Seen::InOrder;
        }
        if tick == self.next {
            self.next += 1;
            Seen::InOrder
        } else if tick > self.next {
            let gap = tick - self.next;
            self.next = tick + 1;
            Seen::Gap(gap)
        } else if tick + 1 == self.next {
            Seen::Duplicate
        } else {
            Seen::OutOfOrder
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Recorder;

    #[test]
    fn sequence_check_counts_gaps_duplicates_and_reordering() {
        let mut r = Recorder::new(0);
        let mut c = SequenceCheck::starting_at(0);
        for t in [0, 1, 2, 2, 5, 3, 6] {
            let s = c.observe(t);
            r.count(s);
        }
        assert_eq!(r.lost_samples, 2, "3 and 4 skipped");
        assert_eq!(r.duplicate_samples, 1);
        assert_eq!(r.out_of_order_samples, 1, "3 arrived after 5");
    }
}
