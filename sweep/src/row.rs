//! One row of `runs.parquet`: a run of one controller on one scenario,
//! with its draws, its metrics (flat, named columns) and its outcome.

use quad_flight::config::Scenario;
use quad_flight::metrics::{ChannelMetrics, Metrics, Task};

use crate::spec::Success;

/// A (run, scenario, controller) result.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// The run's index in the sweep.
    pub run: u64,
    /// The scenario flown.
    pub scenario: Scenario,
    /// The controller's name in the spec (`nsmc-smo`, `nsmc-smo-linear`).
    pub controller_name: String,
    /// Its control law, as `metrics.json` names it (`nsmc`, `smc`, `pid`).
    pub controller: String,
    /// Its observer, as `metrics.json` names it (`smo`, `fd`, `gyro`).
    pub observer: String,
    /// The flight's seed (`--seed`).
    pub seed: u64,
    /// The drawn values, in spec order (a factor when the parameter is relative).
    pub params: Vec<toml::Value>,
    /// Whether the flight stopped before its end (diverged, or its config was refused).
    pub failed: bool,
    /// First tick that did not complete.
    pub fail_tick: Option<u64>,
    /// Its time \[s\].
    pub fail_time_s: Option<f64>,
    /// Why it stopped.
    pub fail_reason: Option<String>,
    /// The columns of [`metric_names`] in order; `None` where a metric does
    /// not apply or is undefined.
    pub metrics: Vec<Option<f64>>,
    /// Whether the run met the spec's success criterion ([`RunRow::judge`]).
    pub success: bool,
    /// `orchestrator sim ...` that flies this row again.
    pub replay: String,
}

/// Per-channel metric columns, `<channel>_<field>`: the fields of
/// `metrics.json`'s channels ([`ChannelMetrics`]), in their order.
const CHANNEL_FIELDS: [&str; 5] = [
    "settling_time_s",
    "overshoot_pct",
    "rms_error",
    "final_error",
    "max_error",
];
const CHANNELS: [&str; 6] = ["phi", "theta", "psi", "z", "x", "y"];

/// Names of the metric columns, in order, in `metrics.json`'s words: per
/// channel (phi, theta, psi in rad; z, x, y in m) the 2 % settling time
/// \[s\], overshoot [%], RMS, final and max error (`phi_settling_time_s` ...
/// `y_max_error`); chattering per input [N/s] (`chattering_u1_per_s` ...,
/// `chattering_u1_u2_per_s`); then the summary figures of `compare`:
/// `settling_time_s` (the later of roll and pitch settling),
/// `pos_rms_error_m`, `pos_final_error_m` (Euclidean norm over x, y, z;
/// scenario A: z only, its horizontal loop is open).
pub fn metric_names() -> Vec<String> {
    let mut v = Vec::new();
    for c in CHANNELS {
        for s in CHANNEL_FIELDS {
            v.push(format!("{c}_{s}"));
        }
    }
    for u in ["u1", "u2", "u3", "u4", "u1_u2"] {
        v.push(format!("chattering_{u}_per_s"));
    }
    v.extend([SETTLING, POS_RMS, POS_FINAL].map(String::from));
    v
}

/// The later of roll and pitch settling \[s\] (regulation's success).
pub const SETTLING: &str = "settling_time_s";
/// The RMS position error \[m\] (tracking's success).
pub const POS_RMS: &str = "pos_rms_error_m";
/// The final position error \[m\].
pub const POS_FINAL: &str = "pos_final_error_m";

/// Index of a metric column by name.
pub fn metric_index(name: &str) -> Option<usize> {
    metric_names().iter().position(|n| n == name)
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn channel(c: &ChannelMetrics) -> [Option<f64>; 5] {
    [
        c.settling_time_s,
        c.overshoot_pct,
        finite(c.rms_error),
        finite(c.final_error),
        finite(c.max_error),
    ]
}

fn pos_norm(s: Scenario, m: &Metrics, f: impl Fn(&ChannelMetrics) -> f64) -> Option<f64> {
    let v = if s == Scenario::A {
        f(&m.z).abs()
    } else {
        (f(&m.x).powi(2) + f(&m.y).powi(2) + f(&m.z).powi(2)).sqrt()
    };
    finite(v)
}

/// The metric columns of a flight (all `None` when it did not fly).
pub fn metric_values(m: Option<&Metrics>, s: Scenario) -> Vec<Option<f64>> {
    let Some(m) = m else {
        return vec![None; metric_names().len()];
    };
    let mut v = Vec::with_capacity(38);
    for (_, c) in m.channels() {
        v.extend(channel(c));
    }
    v.extend(m.chattering_per_s.iter().map(|x| finite(*x)));
    v.push(finite(m.chattering_u1_u2_per_s));
    let settling = match (m.phi.settling_time_s, m.theta.settling_time_s) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    };
    v.push(settling);
    v.push(pos_norm(s, m, |c| c.rms_error));
    v.push(pos_norm(s, m, |c| c.final_error));
    v
}

impl RunRow {
    /// Metric `name`.
    pub fn metric(&self, name: &str) -> Option<f64> {
        metric_index(name).and_then(|i| self.metrics.get(i).copied().flatten())
    }

    /// Success: the whole flight flown and, for a regulation task, roll and
    /// pitch inside the 2 % band for good within `settle_within_s`; for a
    /// tracking task an RMS position error of at most `max_pos_rms_m`.
    pub fn judge(&self, task: Task, s: &Success) -> bool {
        if self.failed {
            return false;
        }
        match task {
            Task::Regulation => self
                .metric(SETTLING)
                .is_some_and(|t| t <= s.settle_within_s),
            Task::Tracking => self.metric(POS_RMS).is_some_and(|e| e <= s.max_pos_rms_m),
        }
    }
}

/// Put `rows` in the order an unsharded sweep writes them: by run index,
/// then scenario, then controller (spec order).
pub fn sort_rows(spec: &crate::spec::Spec, rows: &mut [RunRow]) {
    rows.sort_by_key(|r| {
        let s = spec.scenarios.iter().position(|s| *s == r.scenario);
        let v = spec
            .variants
            .iter()
            .position(|v| v.name == r.controller_name);
        (r.run, s.unwrap_or(usize::MAX), v.unwrap_or(usize::MAX))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flight's metrics with a different value in every field.
    fn distinct() -> Metrics {
        let c = |k: f64| ChannelMetrics {
            settling_time_s: Some(k + 0.1),
            overshoot_pct: Some(k + 0.2),
            rms_error: k + 0.3,
            final_error: k + 0.4,
            max_error: k + 0.5,
        };
        Metrics {
            phi: c(1.0),
            theta: c(2.0),
            psi: c(3.0),
            z: c(4.0),
            x: c(5.0),
            y: c(6.0),
            chattering_per_s: [7.1, 7.2, 7.3, 7.4],
            chattering_u1_u2_per_s: 7.5,
        }
    }

    #[test]
    fn every_metric_column_is_named_and_valued_as_in_metrics_json() {
        let m = distinct();
        let row = RunRow {
            run: 0,
            scenario: Scenario::B,
            controller_name: "nsmc-smo".into(),
            controller: "nsmc".into(),
            observer: "smo".into(),
            seed: 1,
            params: vec![],
            failed: false,
            fail_tick: None,
            fail_time_s: None,
            fail_reason: None,
            metrics: metric_values(Some(&m), Scenario::B),
            success: false,
            replay: String::new(),
        };
        let json = serde_json::to_value(&m).expect("metrics as JSON");
        let mut named = 0;
        for (channel, _) in m.channels() {
            let fields = json[channel].as_object().expect("a channel is an object");
            assert_eq!(fields.len(), CHANNEL_FIELDS.len(), "{channel}");
            for (key, value) in fields {
                let column = format!("{channel}_{key}");
                assert_eq!(row.metric(&column), value.as_f64(), "{column}");
                named += 1;
            }
        }
        for (i, v) in json["chattering_per_s"]
            .as_array()
            .expect("chattering per input")
            .iter()
            .enumerate()
        {
            let column = format!("chattering_u{}_per_s", i + 1);
            assert_eq!(row.metric(&column), v.as_f64(), "{column}");
            named += 1;
        }
        let both = "chattering_u1_u2_per_s";
        assert_eq!(row.metric(both), json[both].as_f64());
        assert_eq!(named + 1 + 3, metric_names().len());
        assert_eq!(row.metric(SETTLING), Some(2.1));
        let rms = (5.3f64.powi(2) + 6.3f64.powi(2) + 4.3f64.powi(2)).sqrt();
        assert_eq!(row.metric(POS_RMS), Some(rms));
    }
}
