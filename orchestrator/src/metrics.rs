//! Flight metrics per channel: 2 % settling time, overshoot, RMS tracking
//! error, final error; and chattering as the total variation of each input
//! per second.
//!
//! Error definitions: attitude channels `phi, theta, psi` are measured
//! against the controller's desired angles (`angle_ref`, eq 20), position
//! channels `z, x, y` against the reference trajectory. All from the true
//! state, not the estimate.

use serde::{Deserialize, Serialize};

use crate::flight::Row;
use quad_common::idx;

/// Metrics of one channel. `None` (JSON `null`) where the metric does not apply.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChannelMetrics {
    /// Time after which `|e|` stays within 2 % of the channel's scale [s];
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
    pub phi: ChannelMetrics,
    pub theta: ChannelMetrics,
    pub psi: ChannelMetrics,
    pub z: ChannelMetrics,
    pub x: ChannelMetrics,
    pub y: ChannelMetrics,
    /// Total variation of `u1..u4` per second of flight [N/s].
    pub chattering_per_s: [f64; 4],
}

impl Metrics {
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

/// Compute the metrics of a flight sampled every `dt_s`.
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
        chattering_per_s: tv,
    }
}

fn opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(v) => format!("{v:.prec$}"),
        None => "-".into(),
    }
}

/// The metrics as a markdown table a person reads.
pub fn table(m: &Metrics) -> String {
    let mut s = String::new();
    s.push_str(
        "| channel | settling 2% [s] | overshoot [%] | RMS error | final error | max error |\n",
    );
    s.push_str("|---|---:|---:|---:|---:|---:|\n");
    for (name, c) in m.channels() {
        let unit = if matches!(name, "phi" | "theta" | "psi") {
            "rad"
        } else {
            "m"
        };
        s.push_str(&format!(
            "| {name} | {} | {} | {:.3e} {unit} | {:.3e} {unit} | {:.3e} {unit} |\n",
            opt(c.settling_time_s, 3),
            opt(c.overshoot_pct, 2),
            c.rms_error,
            c.final_error,
            c.max_error
        ));
    }
    s.push_str("\n| input | u1 | u2 | u3 | u4 |\n|---|---:|---:|---:|---:|\n");
    let t = m.chattering_per_s;
    s.push_str(&format!(
        "| chattering (total variation) [N/s] | {:.3} | {:.3} | {:.3} | {:.3} |\n",
        t[0], t[1], t[2], t[3]
    ));
    s
}
