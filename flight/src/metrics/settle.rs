//! The 2 % settling time of the streamed metrics ([`super::Accumulator`]):
//! the time of the row after the last row whose `|e|` lies above the final
//! band `0.02 scale`, found without keeping the flight's rows.
//!
//! The rows come in blocks of [`BLOCK`] (`|e|` of the six channels and the
//! row's time, [`BlockRow`]); a full block is merged into one
//! [`SettleStack`] per channel at once, with the band of that moment (issue
//! 18: one pass over a block's 64 rows a channel instead of the stack's
//! work a row; the result is the same row, so the same bits).

/// Rows of a block: merged into the stacks once it is full.
pub(super) const BLOCK: usize = 64;

/// Where a block row holds the row's time (`|e|` of channel `c` at `c`, `0..6`).
pub(super) const T: usize = 6;

/// One row of a block: `|e|` of the six channels, the row's time [s], a pad.
pub(super) type BlockRow = [f64; 8];

/// `0.02 scale`, the band of a scale; NaN (it compares false with
/// everything) as minus infinity, which keeps every candidate.
#[inline]
pub(super) fn pruning_band(scale: f64) -> f64 {
    let band = 0.02 * scale;
    if band.is_nan() {
        f64::NEG_INFINITY
    } else {
        band
    }
}

/// Suffix maxima of `|e|` of one channel above its band: `(row index, |e|,
/// time of the next row)`, `|e|` strictly decreasing from bottom to top.
///
/// The band only grows (the scale is a running max), so a row at or below
/// the band of any moment can never be the last excursion above the final
/// band, nor can a row with a later row at least as large: neither is kept.
/// The latest row above the final band is then the topmost entry above it.
/// The stack stays small (`O(log n)` for noisy errors; at worst as long as a
/// strictly decreasing run of errors above the band).
#[derive(Debug, Clone)]
pub(super) struct SettleStack {
    stack: Vec<(u64, f64, f64)>,
    /// The largest band the stack was pruned at: every entry lies above it,
    /// so a block whose band is not larger has nothing to prune.
    pruned: f64,
}

impl SettleStack {
    pub(super) fn new() -> Self {
        SettleStack {
            stack: Vec::with_capacity(64),
            pruned: f64::NEG_INFINITY,
        }
    }

    /// Merge the block `rows` (rows `n0, n0 + 1, ...`) of channel `c`
    /// against `band` ([`pruning_band`] of the scale after the block).
    pub(super) fn merge(&mut self, n0: u64, rows: &[BlockRow], c: usize, band: f64) {
        let Some(first) = rows.first() else {
            return;
        };
        // The row after the last row of the block before is this block's first.
        if let Some(top) = self.stack.last_mut() {
            if top.0 + 1 == n0 {
                top.2 = first[T];
            }
        }
        if band > self.pruned {
            while self.stack.last().is_some_and(|top| top.1 <= band) {
                self.stack.pop();
            }
            self.pruned = band;
        }
        // The block's rows above the band and above every later row of the
        // block, latest first (so with increasing `|e|`).
        let mut cand = [(0u64, 0.0f64, 0.0f64); BLOCK];
        let mut k = 0;
        let mut above = band;
        for (j, r) in rows.iter().enumerate().rev() {
            let a = r[c];
            if a > above {
                let t_next = rows.get(j + 1).map_or(f64::NAN, |next| next[T]);
                if let Some(slot) = cand.get_mut(k) {
                    *slot = (n0 + j as u64, a, t_next);
                }
                k += 1;
                above = a;
            }
        }
        let cand = &cand[..k.min(BLOCK)];
        // The earliest candidate is the block's largest `|e|` above the band:
        // every entry it is not smaller than has a later row at least as large.
        if let Some(&(_, largest, _)) = cand.last() {
            while self.stack.last().is_some_and(|top| top.1 <= largest) {
                self.stack.pop();
            }
        }
        self.stack.extend(cand.iter().rev());
    }

    /// The settling time of channel `c` after `n` rows: the time of the row
    /// after the last row above `band` (the final `0.02 scale`), `Some(0.0)`
    /// when there is none or the band is NaN, `None` when it is the last
    /// row. `pending` holds the rows `n - pending.len() ..` not yet merged.
    pub(super) fn settling_time(
        &self,
        pending: &[BlockRow],
        c: usize,
        n: u64,
        band: f64,
    ) -> Option<f64> {
        let n_pending = n - pending.len() as u64;
        let last = match pending.iter().rposition(|r| r[c] > band) {
            Some(j) => Some((
                n_pending + j as u64,
                pending.get(j + 1).map_or(f64::NAN, |next| next[T]),
            )),
            None => self
                .stack
                .iter()
                .rev()
                .find(|s| s.1 > band)
                .map(|s| match pending.first() {
                    Some(next) if s.0 + 1 == n_pending => (s.0, next[T]),
                    _ => (s.0, s.2),
                }),
        };
        match last {
            _ if band.is_nan() => Some(0.0),
            None => Some(0.0),
            Some((i, _)) if i + 1 >= n => None,
            Some((_, t_next)) => Some(t_next),
        }
    }
}
