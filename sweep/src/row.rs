//! One row of `runs.parquet`: a run of one controller on one scenario,
//! with its draws, its metrics (flat, named columns) and its outcome.

use quad_flight::config::Scenario;
use quad_flight::metrics::{ChannelMetrics, Metrics, Task};

use crate::spec::Success;

/// A (run, scenario, controller) result.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    pub run: u64,
    pub scenario: Scenario,
    /// The controller's label in the spec (`nsmc-smo`, `nsmc-smo-linear`).
    pub law: String,
    pub controller: String,
    pub observer: String,
    /// The flight's seed (`--seed`).
    pub seed: u64,
    /// The drawn values, in spec order (a factor when the parameter is relative).
    pub params: Vec<toml::Value>,
    pub failed: bool,
    /// First tick that did not complete.
    pub fail_tick: Option<u64>,
    /// Its time [s].
    pub fail_time_s: Option<f64>,
    pub fail_reason: Option<String>,
    /// [`METRICS`] in order; `None` where a metric does not apply or is undefined.
    pub metrics: Vec<Option<f64>>,
    pub success: bool,
    /// `orchestrator sim ...` that flies this row again.
    pub replay: String,
}

/// Per-channel metric columns, `<channel>_<suffix>`.
const CHANNEL_SUFFIXES: [&str; 5] = ["settling_s", "overshoot_pct", "rms", "final", "max"];
const CHANNELS: [&str; 6] = ["phi", "theta", "psi", "z", "x", "y"];

/// Names of the metric columns, in order: per channel (phi, theta, psi in
/// rad; z, x, y in m) the 2 % settling time [s], overshoot [%], RMS, final
/// and max error; chattering per input [N/s]; then the summary figures of
/// `compare`: `settling_s` (the later of roll and pitch settling),
/// `pos_rms_m`, `pos_final_m` (Euclidean norm over x, y, z; scenario A: z
/// only, its horizontal loop is open).
pub fn metric_names() -> Vec<String> {
    let mut v = Vec::new();
    for c in CHANNELS {
        for s in CHANNEL_SUFFIXES {
            v.push(format!("{c}_{s}"));
        }
    }
    for u in ["u1", "u2", "u3", "u4", "u1_u2"] {
        v.push(format!("chattering_{u}_per_s"));
    }
    v.extend(["settling_s", "pos_rms_m", "pos_final_m"].map(String::from));
    v
}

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
                .metric("settling_s")
                .is_some_and(|t| t <= s.settle_within_s),
            Task::Tracking => self
                .metric("pos_rms_m")
                .is_some_and(|e| e <= s.max_pos_rms_m),
        }
    }
}

/// Put `rows` in the order an unsharded sweep writes them: by run index,
/// then scenario, then controller (spec order).
pub fn sort_rows(spec: &crate::spec::Spec, rows: &mut [RunRow]) {
    rows.sort_by_key(|r| {
        let s = spec.scenarios.iter().position(|s| *s == r.scenario);
        let v = spec.variants.iter().position(|v| v.name == r.law);
        (r.run, s.unwrap_or(usize::MAX), v.unwrap_or(usize::MAX))
    });
}
