//! A bounded series of rows for the figures: every `m`-th row, `m` doubling
//! whenever the buffer is full, plus always the latest row. Memory is at
//! most [`Decimated::CAPACITY`] rows whatever the flight's length; a flight
//! of up to `CAPACITY` ticks keeps every row. The figures decimate further
//! (min/max per bucket, see `quad_plot::draw`) to what a page shows.

use quad_flight::Row;

/// Rows kept for plotting.
#[derive(Debug, Clone)]
pub struct Decimated {
    /// Rows whose index is a multiple of `stride`, in order.
    rows: Vec<Row>,
    /// Keep every `stride`-th row (a power of two).
    stride: u64,
    /// Rows offered so far.
    seen: u64,
    /// The latest row offered, when it is not in `rows`.
    last: Option<Row>,
}

impl Default for Decimated {
    fn default() -> Self {
        Self::new()
    }
}

impl Decimated {
    /// Most rows held (about 2.2 MB).
    pub const CAPACITY: usize = 4096;

    /// The buffer is reserved and its pages touched here, before the first
    /// tick: pushing never allocates or page-faults in a real-time loop, and
    /// resident memory is flat from the first tick on.
    pub fn new() -> Self {
        let mut rows = vec![Row::zeroed(); Self::CAPACITY];
        rows.clear();
        Decimated {
            rows,
            stride: 1,
            seen: 0,
            last: None,
        }
    }

    /// Offer the next row of the flight; allocation-free.
    pub fn push(&mut self, r: &Row) {
        if self.seen.is_multiple_of(self.stride) {
            if self.rows.len() == Self::CAPACITY {
                // Keep every other row: those at multiples of the doubled stride.
                let mut i = 0;
                self.rows.retain(|_| {
                    i += 1;
                    (i - 1) % 2 == 0
                });
                self.stride *= 2;
            }
            if self.seen.is_multiple_of(self.stride) {
                self.rows.push(*r);
                self.last = None;
            } else {
                self.last = Some(*r);
            }
        } else {
            self.last = Some(*r);
        }
        self.seen += 1;
    }

    /// The kept rows in order, the latest row last.
    pub fn into_rows(mut self) -> Vec<Row> {
        self.rows.extend(self.last.take());
        self.rows
    }

    /// Every row kept so far is one of every `stride()`.
    pub fn stride(&self) -> u64 {
        self.stride
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(k: u64) -> Row {
        let mut r = Row::zeroed();
        r.tick = k;
        r
    }

    #[test]
    fn short_flights_keep_every_row() {
        let mut d = Decimated::new();
        for k in 0..1000 {
            d.push(&row(k));
        }
        let rows = d.into_rows();
        assert_eq!(rows.len(), 1000);
        assert!(rows.iter().enumerate().all(|(i, r)| r.tick == i as u64));
    }

    #[test]
    fn long_flights_stay_bounded_evenly_spaced_with_the_last_row() {
        let mut d = Decimated::new();
        let n = 1_000_003;
        for k in 0..n {
            d.push(&row(k));
        }
        let stride = d.stride();
        let rows = d.into_rows();
        assert!(rows.len() <= Decimated::CAPACITY + 1, "{}", rows.len());
        assert!(rows.len() > Decimated::CAPACITY / 2);
        assert_eq!(rows.first().map(|r| r.tick), Some(0));
        assert_eq!(rows.last().map(|r| r.tick), Some(n - 1));
        for w in rows[..rows.len() - 1].windows(2) {
            assert_eq!(w[1].tick - w[0].tick, stride);
        }
    }
}
