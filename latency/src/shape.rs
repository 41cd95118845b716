//! What a run flew, as far as its latency depends on it: the placement, the
//! waits, the wake-up event, the mode and rate, the scenario, the controller
//! and the machine. Two runs are compared only when these agree: a base that
//! flew `alternate` and a change that flew `orch-alone` differ by the
//! pipeline they ran, not by the build.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::Value;

/// A run folder whose reports cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ShapeError {
    /// The file cannot be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not JSON.
    #[error("{} is not a run's report: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
}

/// The fields of a run that must agree for its latency to be compared.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RunShape {
    /// `(field, value)` in a fixed order, each as the report writes it.
    pub fields: Vec<(&'static str, String)>,
}

/// One field in which two runs differ.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Difference {
    /// The field, e.g. `placement`.
    pub field: &'static str,
    /// Its value in the base and in the new run.
    pub base: String,
    /// See `base`.
    pub new: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {} against {}", self.field, self.new, self.base)
    }
}

fn read(path: &Path) -> Result<Value, ShapeError> {
    let text = std::fs::read_to_string(path).map_err(|source| ShapeError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ShapeError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// A value as text: strings bare, `null` as `-`, anything else as JSON.
fn text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Null => "-".to_string(),
        other => other.to_string(),
    }
}

impl RunShape {
    /// The shape of the run in `dir` (its `latency.json`, and `metrics.json`
    /// for the scenario: a folder holding only the latency report has the
    /// scenario `-`, which matches only another such folder).
    pub fn load(dir: &Path) -> Result<RunShape, ShapeError> {
        let l = read(&dir.join("latency.json"))?;
        let metrics = dir.join("metrics.json");
        let m = if metrics.exists() {
            read(&metrics)?
        } else {
            Value::Null
        };
        Ok(RunShape::of(&l, &m))
    }

    /// The shape of a run from its `latency.json` and `metrics.json`.
    pub fn of(latency: &Value, metrics: &Value) -> RunShape {
        let l = |k: &str| text(&latency[k]);
        RunShape {
            fields: vec![
                ("placement", l("placement_name")),
                ("cores", l("placement")),
                ("wait", l("wait_strategy")),
                ("event", l("event")),
                ("mode", l("mode")),
                ("rate_hz", l("rate_hz")),
                ("scenario", text(&metrics["scenario"])),
                ("controller", l("controller")),
                ("observer", l("observer")),
                ("machine", l("cpu")),
            ],
        }
    }

    /// The fields in which `new` differs from `self`.
    pub fn differences(&self, new: &RunShape) -> Vec<Difference> {
        self.fields
            .iter()
            .zip(&new.fields)
            .filter(|((_, a), (_, b))| a != b)
            .map(|((field, a), (_, b))| Difference {
                field,
                base: a.clone(),
                new: b.clone(),
            })
            .collect()
    }

    /// One value, by field name.
    pub fn get(&self, field: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(f, _)| *f == field)
            .map(|(_, v)| v.as_str())
    }
}

/// The differences of every run in `runs` from the first, each named by
/// its folder: empty when they all flew one shape.
pub fn mismatches(runs: &[(PathBuf, RunShape)]) -> Vec<String> {
    let Some((first_dir, first)) = runs.first() else {
        return Vec::new();
    };
    runs.iter()
        .skip(1)
        .flat_map(|(dir, s)| {
            first.differences(s).into_iter().map(move |d| {
                format!(
                    "{}: {} {} against {} in {}",
                    dir.display(),
                    d.field,
                    d.new,
                    d.base,
                    first_dir.display()
                )
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn run(placement: &str, wait: &str) -> RunShape {
        RunShape::of(
            &json!({"placement_name": placement, "placement": {"plant": 1},
                    "wait_strategy": wait, "event": "futex", "mode": "lockstep",
                    "rate_hz": null, "controller": "nsmc", "observer": "smo",
                    "cpu": "AMD EPYC, 2 cores"}),
            &json!({"scenario": "B"}),
        )
    }

    #[test]
    fn runs_of_one_shape_agree_and_others_name_each_difference() {
        let a = run("alternate", "yield");
        assert!(a.differences(&run("alternate", "yield")).is_empty());
        let d = a.differences(&run("orch-alone", "block"));
        assert_eq!(
            d.iter().map(|d| d.field).collect::<Vec<_>>(),
            ["placement", "wait"]
        );
        assert_eq!(d[0].to_string(), "placement orch-alone against alternate");
        assert_eq!(a.get("rate_hz"), Some("-"));
        let m = mismatches(&[
            ("a".into(), a.clone()),
            ("b".into(), a.clone()),
            ("c".into(), run("one-core", "yield")),
        ]);
        assert_eq!(m, ["c: placement one-core against alternate in a"]);
    }
}
