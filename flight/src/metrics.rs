//! Flight metrics per channel: 2 % settling time, overshoot, RMS tracking
//! error, final error; and chattering as the total variation of each input
//! per second ("chattering" alone always means u1 + u2, the two attitude
//! inputs: [`Metrics::chattering_u1_u2_per_s`]).
//!
//! Computed incrementally while the rows stream in ([`Accumulator`]), with
//! exactly the bits of the whole-flight definition ([`compute`], kept as the
//! test oracle): the same summation order, the settling time from a monotone
//! stack of suffix maxima, the final error from a ring buffer of the last
//! second, the overshoot from running extremes.
//!
//! Error definitions: attitude channels `phi, theta, psi` are measured
//! against the controller's desired angles (`angle_ref`, eq 20), position
//! channels `z, x, y` against the reference trajectory. All from the true
//! state, not the estimate.

use serde::{Deserialize, Serialize};

use crate::flight::Row;
use quad_common::idx;

mod settle;

use settle::{pruning_band, BlockRow, SettleStack, BLOCK, T};

/// Metrics of one channel. `None` (JSON `null`) where the metric does not apply.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChannelMetrics {
    /// Time after which `|e|` stays within 2 % of the channel's scale \[s\];
    /// the scale is `max(|e(0)|, range of the reference)`. `None`: no
    /// motion to settle (scale < [`MIN_SCALE`]) or never settled.
    pub settling_time_s: Option<f64>,
    /// Largest excursion past the final reference, against the direction of
    /// the initial error, in % of the step from the initial value to the
    /// final reference. `None` when that step is < [`MIN_SCALE`].
    pub overshoot_pct: Option<f64>,
    /// Root mean square of the tracking error over the whole flight [rad or m].
    pub rms_error: f64,
    /// Mean absolute tracking error over the last second (or the last 10 %
    /// of a shorter flight) [rad or m].
    pub final_error: f64,
    /// Largest absolute tracking error [rad or m].
    pub max_error: f64,
}

/// All metrics of one flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Roll \[rad\].
    pub phi: ChannelMetrics,
    /// Pitch \[rad\].
    pub theta: ChannelMetrics,
    /// Yaw \[rad\].
    pub psi: ChannelMetrics,
    /// Altitude \[m\].
    pub z: ChannelMetrics,
    /// x position \[m\].
    pub x: ChannelMetrics,
    /// y position \[m\].
    pub y: ChannelMetrics,
    /// Total variation of `u1..u4` per second of flight [N/s].
    pub chattering_per_s: [f64; 4],
    /// Chattering: the total variation of `u1` plus that of `u2` per second
    /// [N/s] (`chattering_per_s[0] + chattering_per_s[1]`); the one
    /// chattering figure of the table, `compare.md` and the README.
    #[serde(default)]
    pub chattering_u1_u2_per_s: f64,
}

impl Metrics {
    /// The channels with their names, in the order `(phi, theta, psi, z, x, y)`.
    pub fn channels(&self) -> [(&'static str, &ChannelMetrics); 6] {
        [
            ("phi", &self.phi),
            ("theta", &self.theta),
            ("psi", &self.psi),
            ("z", &self.z),
            ("x", &self.x),
            ("y", &self.y),
        ]
    }
}

/// Value and reference of channel `c` (0..6 in [`quad_common::CHANNELS`] order) in a row.
fn channel(r: &Row, c: usize) -> (f64, f64) {
    match c {
        0 => (r.truth[idx::PHI], r.cmd.angle_ref[0]),
        1 => (r.truth[idx::THETA], r.cmd.angle_ref[1]),
        2 => (r.truth[idx::PSI], r.cmd.angle_ref[2]),
        3 => (r.truth[idx::Z], r.reference.pos[2]),
        4 => (r.truth[idx::X], r.reference.pos[0]),
        _ => (r.truth[idx::Y], r.reference.pos[1]),
    }
}

/// Below this scale (0.01 rad or 0.01 m) a channel has no step worth
/// settling: its settling time and overshoot are `None`.
pub const MIN_SCALE: f64 = 0.01;

fn channel_metrics(rows: &[Row], c: usize, dt_s: f64) -> ChannelMetrics {
    let n = rows.len();
    if n == 0 {
        return ChannelMetrics {
            settling_time_s: None,
            overshoot_pct: None,
            rms_error: f64::NAN,
            final_error: f64::NAN,
            max_error: f64::NAN,
        };
    }
    let e: Vec<f64> = rows
        .iter()
        .map(|r| {
            let (y, yr) = channel(r, c);
            y - yr
        })
        .collect();
    let (y0, r0) = channel(&rows[0], c);
    let (_, r_end) = channel(&rows[n - 1], c);
    let (rmin, rmax) = rows
        .iter()
        .map(|r| channel(r, c).1)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let scale = (y0 - r0).abs().max(rmax - rmin);
    let settling_time_s = if scale < MIN_SCALE {
        None
    } else {
        let band = 0.02 * scale;
        match e.iter().rposition(|v| v.abs() > band) {
            None => Some(0.0),
            Some(i) if i + 1 >= n => None,
            Some(i) => Some(rows[i + 1].t_s),
        }
    };
    let step = r_end - y0;
    let overshoot_pct = if step.abs() < MIN_SCALE {
        None
    } else {
        let dir = step.signum();
        let worst = rows
            .iter()
            .map(|r| (channel(r, c).0 - r_end) * dir)
            .fold(0.0f64, f64::max);
        Some(100.0 * worst / step.abs())
    };
    let rms_error = (e.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let tail = ((1.0 / dt_s).round() as usize).min((n / 10).max(1)).max(1);
    let final_error = e[n - tail..].iter().map(|v| v.abs()).sum::<f64>() / tail as f64;
    let max_error = e.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    ChannelMetrics {
        settling_time_s,
        overshoot_pct,
        rms_error,
        final_error,
        max_error,
    }
}

/// Compute the metrics of a whole flight sampled every `dt_s` (the
/// definition, and the test oracle of [`Accumulator`]).
pub fn compute(rows: &[Row], dt_s: f64) -> Metrics {
    let mut tv = [0.0; 4];
    for w in rows.windows(2) {
        for (i, t) in tv.iter_mut().enumerate() {
            *t += (w[1].cmd.u[i] - w[0].cmd.u[i]).abs();
        }
    }
    let duration = (rows.len() as f64 * dt_s).max(dt_s);
    for t in tv.iter_mut() {
        *t /= duration;
    }
    Metrics {
        phi: channel_metrics(rows, 0, dt_s),
        theta: channel_metrics(rows, 1, dt_s),
        psi: channel_metrics(rows, 2, dt_s),
        z: channel_metrics(rows, 3, dt_s),
        x: channel_metrics(rows, 4, dt_s),
        y: channel_metrics(rows, 5, dt_s),
        chattering_u1_u2_per_s: tv[0] + tv[1],
        chattering_per_s: tv,
    }
}

fn opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(v) => format!("{v:.prec$}"),
        None => "-".into(),
    }
}

/// What a scenario asks of the controller, which decides the metrics a
/// control engineer reads in the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Hold a point or step to one (scenarios A, C): settling and overshoot.
    Regulation,
    /// Follow a moving reference (scenario B): RMS and max tracking error.
    Tracking,
}

impl Task {
    /// The task of a reference trajectory: `MinJerk` tracks, `Hold` and `Step` regulate.
    pub fn of(reference: &quad_controller::reference::Trajectory) -> Self {
        use quad_controller::reference::Trajectory;
        match reference {
            Trajectory::MinJerk { .. } => Task::Tracking,
            Trajectory::Hold { .. } | Trajectory::Step { .. } => Task::Regulation,
        }
    }
}

fn unit(channel: &str) -> &'static str {
    if matches!(channel, "phi" | "theta" | "psi") {
        "rad"
    } else {
        "m"
    }
}

/// The metrics as a markdown table a person reads: for a regulation task
/// the 2 % settling time and the overshoot past the final set point (with the
/// final error), for a tracking task the RMS and max tracking error (with the
/// final error); then the chattering.
pub fn table(m: &Metrics, task: Task) -> String {
    let mut s = String::new();
    match task {
        Task::Regulation => {
            s.push_str("| channel | settling 2% [s] | overshoot [%] | final error |\n");
            s.push_str("|---|---:|---:|---:|\n");
            for (name, c) in m.channels() {
                let unit = unit(name);
                s.push_str(&format!(
                    "| {name} | {} | {} | {:.3e} {unit} |\n",
                    opt(c.settling_time_s, 3),
                    opt(c.overshoot_pct, 2),
                    c.final_error,
                ));
            }
        }
        Task::Tracking => {
            s.push_str("| channel | RMS tracking error | max tracking error | final error |\n");
            s.push_str("|---|---:|---:|---:|\n");
            for (name, c) in m.channels() {
                let unit = unit(name);
                s.push_str(&format!(
                    "| {name} | {:.3e} {unit} | {:.3e} {unit} | {:.3e} {unit} |\n",
                    c.rms_error, c.max_error, c.final_error
                ));
            }
        }
    }
    let t = m.chattering_per_s;
    s.push_str(&format!(
        "\nchattering (total variation of u1 + u2 per second): {:.3} N/s (u1 {:.3}, u2 {:.3}, u3 {:.3}, u4 {:.3} N/s)\n",
        m.chattering_u1_u2_per_s, t[0], t[1], t[2], t[3]
    ));
    s
}

/// Value and reference of the six channels of a row ([`channel`] of each).
#[inline(always)]
fn channels6(r: &Row) -> ([f64; 6], [f64; 6]) {
    let (x, a, p) = (&r.truth, &r.cmd.angle_ref, &r.reference.pos);
    (
        [
            x[idx::PHI],
            x[idx::THETA],
            x[idx::PSI],
            x[idx::Z],
            x[idx::X],
            x[idx::Y],
        ],
        [a[0], a[1], a[2], p[2], p[0], p[1]],
    )
}

/// The metrics of a flight computed while its rows stream in: constant
/// memory (a block of the last rows, a ring of one second of errors and a
/// small stack per channel), exactly the bits of [`compute`] on the same
/// rows (each channel's sums in the same order). The running figures are
/// kept channel by channel in arrays (one loop over the six channels a
/// row); a row's six `|e|` and its time go side by side into a block of
/// `settle::BLOCK` rows, which, once full, goes into the ring and the settling
/// stacks at once (the stacks' work and the ring's once a block).
#[derive(Debug, Clone)]
pub struct Accumulator {
    dt_s: f64,
    n: u64,
    y0: [f64; 6],
    r0: [f64; 6],
    r_end: [f64; 6],
    rmin: [f64; 6],
    rmax: [f64; 6],
    ymin: [f64; 6],
    ymax: [f64; 6],
    sum_sq: [f64; 6],
    max_abs: [f64; 6],
    stacks: [SettleStack; 6],
    /// The rows since the last full block (`block_len` of them): `|e|` and time.
    block: [BlockRow; BLOCK],
    block_len: usize,
    /// `|e|` of the last `ring.len()` rows before the block; `ring_next` is the oldest.
    ring: Vec<[f64; 6]>,
    ring_next: usize,
    tv: [f64; 4],
    prev_u: Option<[f64; 4]>,
}

impl Accumulator {
    /// An empty accumulator for a flight at `dt_s` \[s\] per tick.
    pub fn new(dt_s: f64) -> Self {
        let window = (1.0 / dt_s).round() as usize;
        Accumulator {
            dt_s,
            n: 0,
            y0: [0.0; 6],
            r0: [0.0; 6],
            r_end: [0.0; 6],
            rmin: [f64::INFINITY; 6],
            rmax: [f64::NEG_INFINITY; 6],
            ymin: [f64::INFINITY; 6],
            ymax: [f64::NEG_INFINITY; 6],
            sum_sq: [0.0; 6],
            max_abs: [0.0; 6],
            stacks: std::array::from_fn(|_| SettleStack::new()),
            block: [[0.0; 8]; BLOCK],
            block_len: 0,
            ring: vec![[0.0; 6]; window.max(1)],
            ring_next: 0,
            tv: [0.0; 4],
            prev_u: None,
        }
    }

    /// Channel `c`'s scale: `max(|e(0)|, range of the reference)`.
    #[inline(always)]
    fn scale(&self, c: usize) -> f64 {
        (self.y0[c] - self.r0[c])
            .abs()
            .max(self.rmax[c] - self.rmin[c])
    }

    /// Take the next row.
    #[inline]
    pub fn push(&mut self, r: &Row) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `push_avx2` only needs the CPU to have AVX and AVX2,
            // which it was just asked (the check is cached by std).
            return unsafe { self.push_avx2(r) };
        }
        self.push_impl(r)
    }

    /// [`Accumulator::push`] compiled for AVX2 (as
    /// `quad_plant::Plant::advance`): the same operations, the same bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2")]
    fn push_avx2(&mut self, r: &Row) {
        self.push_impl(r)
    }

    /// The body of [`Accumulator::push`].
    #[inline(always)]
    fn push_impl(&mut self, r: &Row) {
        let (y, yr) = channels6(r);
        if self.n == 0 {
            self.y0 = y;
            self.r0 = yr;
        }
        let mut a: BlockRow = [0.0; 8];
        for c in 0..6 {
            let e = y[c] - yr[c];
            self.r_end[c] = yr[c];
            self.rmin[c] = self.rmin[c].min(yr[c]);
            self.rmax[c] = self.rmax[c].max(yr[c]);
            self.ymin[c] = self.ymin[c].min(y[c]);
            self.ymax[c] = self.ymax[c].max(y[c]);
            self.sum_sq[c] += e * e;
            a[c] = e.abs();
            self.max_abs[c] = self.max_abs[c].max(a[c]);
        }
        a[T] = r.t_s;
        if let Some(slot) = self.block.get_mut(self.block_len) {
            *slot = a;
        }
        self.block_len += 1;
        if let Some(p) = self.prev_u {
            for (i, t) in self.tv.iter_mut().enumerate() {
                *t += (r.cmd.u[i] - p[i]).abs();
            }
        }
        self.prev_u = Some(r.cmd.u);
        self.n += 1;
        if self.block_len >= BLOCK {
            self.flush_block();
        }
    }

    /// The full block into the ring and the settling stacks (the band of
    /// each channel's scale now: no larger than the final one).
    #[inline(never)]
    fn flush_block(&mut self) {
        let rows = &self.block[..self.block_len.min(BLOCK)];
        let n0 = self.n - rows.len() as u64;
        for c in 0..6 {
            let band = pruning_band(self.scale(c));
            self.stacks[c].merge(n0, rows, c, band);
        }
        // A compare, not `% len` (no integer division a row).
        for r in rows {
            if let Some(slot) = self.ring.get_mut(self.ring_next) {
                slot.copy_from_slice(&r[..6]);
            }
            self.ring_next += 1;
            if self.ring_next >= self.ring.len() {
                self.ring_next = 0;
            }
        }
        self.block_len = 0;
    }

    /// Channel `c`'s metrics of the rows so far, bit-identical to [`channel_metrics`].
    fn finish_channel(&self, c: usize) -> ChannelMetrics {
        let n = self.n;
        if n == 0 {
            return channel_metrics(&[], 0, self.dt_s);
        }
        let scale = self.scale(c);
        let settling_time_s = if scale < MIN_SCALE {
            None
        } else {
            let pending = &self.block[..self.block_len.min(BLOCK)];
            self.stacks[c].settling_time(pending, c, n, 0.02 * scale)
        };
        let step = self.r_end[c] - self.y0[c];
        let overshoot_pct = if step.abs() < MIN_SCALE {
            None
        } else {
            let dir = step.signum();
            // Rounding is monotone: max (y - r) dir is (max y - r) for dir > 0, (min y - r) dir else.
            let y = if dir > 0.0 {
                self.ymax[c]
            } else {
                self.ymin[c]
            };
            let worst = 0.0f64.max((y - self.r_end[c]) * dir);
            Some(100.0 * worst / step.abs())
        };
        let rms_error = (self.sum_sq[c] / n as f64).sqrt();
        let n_us = n as usize;
        let tail = ((1.0 / self.dt_s).round() as usize)
            .min((n_us / 10).max(1))
            .max(1);
        let w = self.ring.len();
        // The last `tail` values, oldest first (tail <= w and tail <= n):
        // those before the block from the ring, then the block's.
        let pending = &self.block[..self.block_len.min(BLOCK)];
        let from_ring = tail.saturating_sub(pending.len());
        let sum = (0..from_ring)
            .map(|i| self.ring[(self.ring_next + w - from_ring + i) % w][c])
            .chain(
                pending[pending.len() - (tail - from_ring)..]
                    .iter()
                    .map(|r| r[c]),
            )
            .sum::<f64>();
        ChannelMetrics {
            settling_time_s,
            overshoot_pct,
            rms_error,
            final_error: sum / tail as f64,
            max_error: self.max_abs[c],
        }
    }

    /// The metrics of the rows so far.
    pub fn finish(&self) -> Metrics {
        let duration = (self.n as f64 * self.dt_s).max(self.dt_s);
        let tv = self.tv.map(|t| t / duration);
        let [phi, theta, psi, z, x, y] = std::array::from_fn(|c| self.finish_channel(c));
        Metrics {
            phi,
            theta,
            psi,
            z,
            x,
            y,
            chattering_u1_u2_per_s: tv[0] + tv[1],
            chattering_per_s: tv,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{self, parse_set, Overrides, Scenario};
    use crate::flight;

    fn rows(s: Scenario, sets: &[&str]) -> (Vec<Row>, f64) {
        let o = Overrides {
            scenario: Some(s),
            config_file: None,
            sets: sets.iter().map(|s| parse_set(s).expect("set")).collect(),
        };
        let cfg = config::load(&o).expect("valid test config");
        (flight::run(&cfg).0, cfg.dt_s)
    }

    fn streamed(rows: &[Row], dt_s: f64) -> Metrics {
        let mut a = Accumulator::new(dt_s);
        for r in rows {
            a.push(r);
        }
        a.finish()
    }

    /// Bit-equality through JSON (what metrics.json holds), NaN and `None` included.
    fn assert_same_bits(a: &Metrics, b: &Metrics, what: &str) {
        let ja = serde_json::to_string(a).expect("json");
        let jb = serde_json::to_string(b).expect("json");
        assert_eq!(ja, jb, "{what}");
        for ((_, x), (_, y)) in a.channels().iter().zip(b.channels().iter()) {
            for (p, q) in [
                (x.rms_error, y.rms_error),
                (x.final_error, y.final_error),
                (x.max_error, y.max_error),
            ] {
                assert_eq!(p.to_bits(), q.to_bits(), "{what}");
            }
            assert_eq!(
                x.settling_time_s.map(f64::to_bits),
                y.settling_time_s.map(f64::to_bits)
            );
            assert_eq!(
                x.overshoot_pct.map(f64::to_bits),
                y.overshoot_pct.map(f64::to_bits)
            );
        }
    }

    #[test]
    fn streamed_metrics_equal_the_whole_flight_definition_for_a_b_c_and_a_divergence() {
        let flights: [(Scenario, &[&str]); 6] = [
            (Scenario::A, &[]),
            (Scenario::A, &["controller=\"smc\"", "observer=\"fd\""]),
            (Scenario::B, &[]),
            (Scenario::C, &["controller=\"pid\""]),
            (Scenario::B, &["duration_s=0.0035"]),
            // Diverges within the first second (docs/decisions.md P3, paper-literal Jr).
            (Scenario::A, &["plant.params.paper_literal_jr=true"]),
        ];
        for (s, sets) in flights {
            let (rows, dt) = rows(s, sets);
            let what = format!("scenario {} {sets:?}, {} rows", s.name(), rows.len());
            assert!(!rows.is_empty(), "{what}");
            // Every prefix length would be too slow; these cover short-flight tails and settling ends.
            for n in [1, 2, 9, 10, 11, 999, 1000, 1001, rows.len() / 2, rows.len()] {
                let n = n.min(rows.len());
                let p = &rows[..n];
                assert_same_bits(
                    &compute(p, dt),
                    &streamed(p, dt),
                    &format!("{what}, first {n}"),
                );
            }
        }
    }

    #[test]
    fn every_prefix_across_block_boundaries_gives_the_definitions_bits() {
        // Noisy errors on six channels with growing reference ranges, late
        // bumps, runs of decreasing errors longer than a block, a NaN row and
        // exact ties: every prefix length up to five blocks and a half, so
        // that the last excursion falls in the unmerged rows, on a block's
        // last row, on the first row after it, and in the stacks.
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut noise = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut rows = Vec::new();
        for k in 0..(5 * BLOCK as u64 + BLOCK as u64 / 2) {
            let mut r = Row::zeroed();
            r.tick = k;
            r.t_s = k as f64 * 1e-2;
            r.cmd.u = [noise(), noise(), noise(), noise()];
            let decay = (-(k as f64) / 40.0).exp();
            r.truth[idx::PHI] = decay + 1e-3 * noise();
            r.truth[idx::THETA] = if (100..200).contains(&k) {
                0.5 - k as f64 * 1e-3
            } else {
                0.0
            };
            // Excursions on the last row of the first three blocks, none in
            // the fourth, one on the first row of the fifth.
            r.cmd.angle_ref[2] = if k < 10 { 0.0 } else { 1.0 };
            let b = BLOCK as u64;
            let bump = (k % b == b - 1 && k < 3 * b) || k == 4 * b;
            r.truth[idx::PSI] = r.cmd.angle_ref[2] + if bump { 0.3 } else { 0.0 };
            r.truth[idx::Z] = 1e-3 * noise();
            r.truth[idx::X] = if k == 150 { f64::NAN } else { 0.01 * noise() };
            r.truth[idx::Y] = if k % 2 == 0 { 0.25 } else { -0.25 };
            r.cmd.angle_ref[1] = if k > 250 { 0.4 } else { 0.0 };
            r.reference.pos[0] = if k > 300 { 1.0 } else { 0.0 };
            rows.push(r);
        }
        for dt in [1e-2, 0.25] {
            for n in 0..=rows.len() {
                let p = &rows[..n];
                assert_same_bits(
                    &compute(p, dt),
                    &streamed(p, dt),
                    &format!("dt {dt}, first {n}"),
                );
            }
        }
    }

    #[test]
    fn the_settling_stack_finds_the_last_excursion_above_the_final_band() {
        // A decaying error with a late bump, on a reference whose range grows at the end.
        let mut rows = Vec::new();
        for k in 0..5000u64 {
            let mut r = Row::zeroed();
            r.tick = k;
            r.t_s = k as f64 * 1e-3;
            let e = (-(k as f64) / 300.0).exp() + if k == 3000 { 0.05 } else { 0.0 };
            r.truth[idx::PHI] = e;
            r.cmd.angle_ref[0] = if k > 4500 { 1.5 } else { 0.0 };
            r.truth[idx::PHI] += r.cmd.angle_ref[0];
            rows.push(r);
        }
        assert_same_bits(&compute(&rows, 1e-3), &streamed(&rows, 1e-3), "synthetic");
        let m = streamed(&rows, 1e-3);
        assert!(m.phi.settling_time_s.is_some());
    }

    #[test]
    fn no_rows_give_nan_metrics_like_the_definition() {
        assert_same_bits(&compute(&[], 1e-3), &streamed(&[], 1e-3), "empty");
    }

    #[test]
    fn the_table_shows_settling_for_regulation_and_tracking_errors_for_tracking() {
        let (rows, dt) = rows(Scenario::B, &["duration_s=2"]);
        let m = compute(&rows, dt);
        let reg = table(&m, Task::Regulation);
        let trk = table(&m, Task::Tracking);
        assert!(reg.contains("settling 2%") && !reg.contains("RMS"), "{reg}");
        assert!(
            trk.contains("RMS tracking error") && !trk.contains("settling"),
            "{trk}"
        );
        assert!(
            trk.contains("chattering (total variation of u1 + u2"),
            "{trk}"
        );
        assert_eq!(
            m.chattering_u1_u2_per_s,
            m.chattering_per_s[0] + m.chattering_per_s[1]
        );
    }

    /// The AVX2 build of `push` (chosen at run time) gives the baseline
    /// build's bits (on a CPU without AVX2 only the baseline runs anyway).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_build_of_push_gives_the_baseline_bits() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        for s in [Scenario::A, Scenario::B, Scenario::C] {
            let (rows, dt_s) = rows(s, &[]);
            let (mut base, mut avx) = (Accumulator::new(dt_s), Accumulator::new(dt_s));
            for r in &rows {
                base.push_impl(r);
                // SAFETY: this CPU has AVX2 (checked above).
                unsafe { avx.push_avx2(r) };
            }
            assert_same_bits(&base.finish(), &avx.finish(), &format!("{s:?}"));
        }
    }
}
