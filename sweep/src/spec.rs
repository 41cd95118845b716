//! The sweep spec (`sweeps/*.toml`): base scenarios, the compared
//! controllers, the number of runs, the base seed and the distributions of
//! the drawn config keys. Read in two steps: serde into the raw tables
//! (unknown fields refused, the field named by its path through
//! `serde_path_to_error`), then [`Spec::from_raw`] checks each value and
//! builds the typed spec. Every refusal is one [`SpecError`] line naming
//! the field (`params[2].high`, `controllers[0].controller`); `main` exits 2.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use quad_flight::config::Scenario;

/// A spec that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("cannot read sweep spec {}: {err}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        err: std::io::Error,
    },
    #[error("sweep spec {}: not valid TOML: {}", path.display(), quad_flight::config::error::one_line(msg))]
    Parse { path: PathBuf, msg: String },
    /// A value refused, named by its path in the spec.
    #[error("invalid sweep spec: `{field}` {msg}")]
    Field { field: String, msg: String },
}

impl SpecError {
    pub fn field(field: impl Into<String>, msg: impl Into<String>) -> Self {
        SpecError::Field {
            field: field.into(),
            msg: msg.into(),
        }
    }
}

/// The spec as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    runs: u64,
    seed: u64,
    scenarios: Vec<String>,
    #[serde(default)]
    set: BTreeMap<String, toml::Value>,
    controllers: Vec<RawController>,
    #[serde(default)]
    params: Vec<RawParam>,
    #[serde(default)]
    success: Success,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawController {
    #[serde(default)]
    name: Option<String>,
    controller: String,
    observer: String,
    #[serde(default)]
    set: BTreeMap<String, toml::Value>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParam {
    name: String,
    #[serde(default)]
    key: Option<String>,
    #[serde(default)]
    keys: Option<Vec<String>>,
    #[serde(default)]
    index: Option<usize>,
    #[serde(default)]
    relative: bool,
    dist: String,
    low: Option<f64>,
    high: Option<f64>,
    mean: Option<f64>,
    std: Option<f64>,
    min: Option<f64>,
    max: Option<f64>,
    values: Option<Vec<toml::Value>>,
}

/// When a run counts as a success (on top of flying the whole duration).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Success {
    /// Regulation scenarios (A, C): both roll and pitch inside the 2 % band
    /// for good by this time [s].
    pub settle_within_s: f64,
    /// Tracking scenarios (B): RMS position error at most this [m] (the
    /// Euclidean norm of the per-axis RMS errors).
    pub max_pos_rms_m: f64,
}

impl Default for Success {
    fn default() -> Self {
        Success {
            settle_within_s: 3.0,
            max_pos_rms_m: 0.05,
        }
    }
}

/// A distribution of one drawn value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Dist {
    /// Uniform on `[low, high)`.
    Uniform { low: f64, high: f64 },
    /// Normal, clipped to `[min, max]` (each optional).
    Normal {
        mean: f64,
        std: f64,
        min: f64,
        max: f64,
    },
    /// One of the values, each equally likely (TOML literals).
    Choice { values: Vec<toml::Value> },
}

/// One drawn parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Param {
    /// Column name in `runs.parquet`.
    pub name: String,
    /// Config keys set to the drawn value (dotted, as `--set` takes them).
    pub keys: Vec<String>,
    /// Set only this element of an array value.
    pub index: Option<usize>,
    /// The drawn value multiplies the scenario's value of each key
    /// (element-wise for arrays) instead of replacing it.
    pub relative: bool,
    pub dist: Dist,
}

impl Param {
    /// Whether the drawn values are numbers (a `Float64` column).
    pub fn is_numeric(&self) -> bool {
        match &self.dist {
            Dist::Choice { values } => values.iter().all(is_number),
            _ => true,
        }
    }

    /// The extreme values the distribution can draw (checked up front).
    pub fn extremes(&self) -> Vec<toml::Value> {
        match &self.dist {
            Dist::Uniform { low, high } => vec![(*low).into(), (*high).into()],
            Dist::Normal {
                mean,
                std,
                min,
                max,
            } => vec![
                (mean - 6.0 * std).max(*min).into(),
                (mean + 6.0 * std).min(*max).into(),
            ],
            Dist::Choice { values } => values.clone(),
        }
    }
}

fn is_number(v: &toml::Value) -> bool {
    matches!(v, toml::Value::Float(_) | toml::Value::Integer(_))
}

/// A compared controller with its observer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Variant {
    /// Label in the results (`nsmc-smo`, or the spec's `name`).
    pub name: String,
    pub controller: String,
    pub observer: String,
    /// Fixed overrides for this controller only, as `--set` text.
    pub sets: Vec<(String, String)>,
}

/// The validated spec.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spec {
    /// Runs per scenario and controller.
    pub runs: u64,
    /// Base seed: run `i`'s draws come from (seed, i) alone.
    pub seed: u64,
    pub scenarios: Vec<Scenario>,
    /// Fixed overrides for every run, as `--set` text.
    pub sets: Vec<(String, String)>,
    pub variants: Vec<Variant>,
    pub params: Vec<Param>,
    pub success: Success,
}

/// Most runs a spec may ask for (a guard against a typo).
pub const MAX_RUNS: u64 = 100_000_000;

impl Spec {
    /// Read and check `path`.
    pub fn read(path: &Path) -> Result<Spec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|err| SpecError::Io {
            path: path.to_path_buf(),
            err,
        })?;
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| SpecError::Parse {
                path: path.to_path_buf(),
                msg: e.to_string(),
            })?;
        Spec::from_table(table)
    }

    /// Deserialise (naming the field) and check.
    pub fn from_table(t: toml::Table) -> Result<Spec, SpecError> {
        let raw: RawSpec =
            serde_path_to_error::deserialize(toml::Value::Table(t)).map_err(|e| {
                let path = match e.path().to_string() {
                    p if p == "." => "<root>".to_string(),
                    p => p,
                };
                SpecError::field(
                    path,
                    quad_flight::config::error::one_line(&e.into_inner().to_string()),
                )
            })?;
        Spec::from_raw(raw)
    }

    fn from_raw(r: RawSpec) -> Result<Spec, SpecError> {
        if r.runs == 0 || r.runs > MAX_RUNS {
            return Err(SpecError::field("runs", format!("must be 1..={MAX_RUNS}")));
        }
        if r.scenarios.is_empty() {
            return Err(SpecError::field("scenarios", "is empty"));
        }
        let mut scenarios = Vec::new();
        for (i, s) in r.scenarios.iter().enumerate() {
            let sc: Scenario = s
                .parse()
                .map_err(|m: String| SpecError::field(format!("scenarios[{i}]"), m))?;
            if scenarios.contains(&sc) {
                return Err(SpecError::field(
                    format!("scenarios[{i}]"),
                    "is listed twice",
                ));
            }
            scenarios.push(sc);
        }
        if r.controllers.is_empty() {
            return Err(SpecError::field("controllers", "is empty"));
        }
        let mut variants: Vec<Variant> = Vec::new();
        for (i, c) in r.controllers.iter().enumerate() {
            let v = variant(c, i)?;
            if variants.iter().any(|w| w.name == v.name) {
                return Err(SpecError::field(
                    format!("controllers[{i}].name"),
                    format!("`{}` is used twice", v.name),
                ));
            }
            variants.push(v);
        }
        let mut params: Vec<Param> = Vec::new();
        for (i, p) in r.params.iter().enumerate() {
            let p = param(p, i)?;
            if params.iter().any(|q| q.name == p.name) || RESERVED.contains(&p.name.as_str()) {
                return Err(SpecError::field(
                    format!("params[{i}].name"),
                    format!("`{}` is used twice or is a column of its own", p.name),
                ));
            }
            params.push(p);
        }
        let s = r.success;
        if !(s.settle_within_s > 0.0 && s.settle_within_s.is_finite()) {
            return Err(SpecError::field(
                "success.settle_within_s",
                "must be positive",
            ));
        }
        if !(s.max_pos_rms_m > 0.0 && s.max_pos_rms_m.is_finite()) {
            return Err(SpecError::field(
                "success.max_pos_rms_m",
                "must be positive",
            ));
        }
        Ok(Spec {
            runs: r.runs,
            seed: r.seed,
            scenarios,
            sets: sets_text(&r.set, "set")?,
            variants,
            params,
            success: s,
        })
    }

    /// A stable 64-bit FNV-1a hash of the validated spec (its JSON form),
    /// as 16 hex digits: shards of one sweep carry the same one.
    pub fn hash(&self) -> String {
        let json = serde_json::to_string(self).unwrap_or_default();
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in json.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}

/// Column names a parameter cannot take.
pub const RESERVED: &[&str] = &[
    "run",
    "scenario",
    "controller",
    "observer",
    "law",
    "seed",
    "failed",
    "fail_tick",
    "fail_time_s",
    "fail_reason",
    "success",
];

fn variant(c: &RawController, i: usize) -> Result<Variant, SpecError> {
    let f = |k: &str| format!("controllers[{i}].{k}");
    if !["nsmc", "smc", "pid"].contains(&c.controller.as_str()) {
        return Err(SpecError::field(
            f("controller"),
            format!("`{}`: expected nsmc, smc or pid", c.controller),
        ));
    }
    if !["smo", "fd", "gyro"].contains(&c.observer.as_str()) {
        return Err(SpecError::field(
            f("observer"),
            format!("`{}`: expected smo, fd or gyro", c.observer),
        ));
    }
    let name = c
        .name
        .clone()
        .unwrap_or_else(|| format!("{}-{}", c.controller, c.observer));
    if name.is_empty() || name.contains(char::is_whitespace) {
        return Err(SpecError::field(f("name"), "must be a non-empty word"));
    }
    let mut sets = vec![
        ("controller".to_string(), c.controller.clone()),
        ("observer".to_string(), c.observer.clone()),
    ];
    sets.extend(sets_text(&c.set, &f("set"))?);
    Ok(Variant {
        name,
        controller: c.controller.clone(),
        observer: c.observer.clone(),
        sets,
    })
}

fn sets_text(
    t: &BTreeMap<String, toml::Value>,
    field: &str,
) -> Result<Vec<(String, String)>, SpecError> {
    t.iter()
        .map(|(k, v)| {
            if k.trim().is_empty() || k.contains(char::is_whitespace) {
                return Err(SpecError::field(
                    format!("{field}.{k}"),
                    "is not a config key",
                ));
            }
            Ok((k.clone(), super::draw::value_text(v)))
        })
        .collect()
}

fn param(p: &RawParam, i: usize) -> Result<Param, SpecError> {
    let f = |k: &str| format!("params[{i}].{k}");
    if p.name.is_empty()
        || !p
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(SpecError::field(
            f("name"),
            "must be letters, digits and `_`",
        ));
    }
    let keys = match (&p.key, &p.keys) {
        (Some(k), None) => vec![k.clone()],
        (None, Some(ks)) if !ks.is_empty() => ks.clone(),
        _ => {
            return Err(SpecError::field(
                f("key"),
                "give exactly one of `key` and `keys` (non-empty)",
            ))
        }
    };
    for (j, k) in keys.iter().enumerate() {
        if k.split('.').any(|s| s.is_empty()) || k.contains(char::is_whitespace) {
            return Err(SpecError::field(
                format!("params[{i}].keys[{j}]"),
                format!("`{k}` is not a config key"),
            ));
        }
    }
    let num = |k: &str, v: Option<f64>| -> Result<f64, SpecError> {
        match v {
            Some(x) if x.is_finite() => Ok(x),
            Some(_) => Err(SpecError::field(f(k), "must be finite")),
            None => Err(SpecError::field(
                f(k),
                format!("is needed by dist = \"{}\"", p.dist),
            )),
        }
    };
    let dist = match p.dist.as_str() {
        "uniform" => {
            let (low, high) = (num("low", p.low)?, num("high", p.high)?);
            if low >= high {
                return Err(SpecError::field(
                    f("high"),
                    format!("must be greater than low ({low})"),
                ));
            }
            Dist::Uniform { low, high }
        }
        "normal" => {
            let (mean, std) = (num("mean", p.mean)?, num("std", p.std)?);
            if std <= 0.0 {
                return Err(SpecError::field(f("std"), "must be positive"));
            }
            let min = p.min.unwrap_or(f64::NEG_INFINITY);
            let max = p.max.unwrap_or(f64::INFINITY);
            if min.is_nan() || max.is_nan() || min >= max {
                return Err(SpecError::field(f("max"), "must be greater than min"));
            }
            Dist::Normal {
                mean,
                std,
                min,
                max,
            }
        }
        "choice" => match &p.values {
            Some(v) if !v.is_empty() => Dist::Choice { values: v.clone() },
            _ => {
                return Err(SpecError::field(
                    f("values"),
                    "is needed (non-empty) by dist = \"choice\"",
                ))
            }
        },
        other => {
            return Err(SpecError::field(
                f("dist"),
                format!("`{other}`: expected uniform, normal or choice"),
            ))
        }
    };
    let unused: &[(&str, bool)] = match dist {
        Dist::Uniform { .. } => &[
            ("mean", p.mean.is_some()),
            ("std", p.std.is_some()),
            ("values", p.values.is_some()),
        ],
        Dist::Normal { .. } => &[
            ("low", p.low.is_some()),
            ("high", p.high.is_some()),
            ("values", p.values.is_some()),
        ],
        Dist::Choice { .. } => &[
            ("low", p.low.is_some()),
            ("mean", p.mean.is_some()),
            ("min", p.min.is_some()),
        ],
    };
    if let Some((k, _)) = unused.iter().find(|(_, set)| *set) {
        return Err(SpecError::field(
            f(k),
            format!("does not apply to dist = \"{}\"", p.dist),
        ));
    }
    let out = Param {
        name: p.name.clone(),
        keys,
        index: p.index,
        relative: p.relative,
        dist,
    };
    if out.relative && !out.is_numeric() {
        return Err(SpecError::field(f("relative"), "needs numeric values"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
runs = 10
seed = 7
scenarios = ["A"]
set = { duration_s = 1.0 }
[[controllers]]
controller = "nsmc"
observer = "smo"
[[controllers]]
controller = "pid"
observer = "gyro"
[[params]]
name = "mass"
key = "plant.mismatch.mass"
dist = "uniform"
low = 0.7
high = 1.3
"#;

    fn spec(text: &str) -> Result<Spec, SpecError> {
        Spec::from_table(text.parse().expect("toml"))
    }

    #[test]
    fn a_good_spec_reads() {
        let s = spec(GOOD).expect("good");
        assert_eq!(s.variants[1].name, "pid-gyro");
        assert_eq!(s.sets, vec![("duration_s".to_string(), "1.0".to_string())]);
        assert_eq!(s.hash(), spec(GOOD).expect("good").hash());
        assert_ne!(
            s.hash(),
            spec(&GOOD.replace("seed = 7", "seed = 8"))
                .expect("ok")
                .hash()
        );
    }

    #[test]
    fn bad_specs_name_the_field() {
        let cases = [
            ("runs = 10", "runs = 0", "runs"),
            ("high = 1.3", "high = 0.5", "params[0].high"),
            ("dist = \"uniform\"", "dist = \"gauss\"", "params[0].dist"),
            (
                "controller = \"pid\"",
                "controller = \"lqr\"",
                "controllers[1].controller",
            ),
            ("scenarios = [\"A\"]", "scenarios = [\"Q\"]", "scenarios[0]"),
            ("low = 0.7", "low = 0.7\nmean = 1.0", "params[0].mean"),
            ("seed = 7", "seed = 7\nrunz = 3", "runz"),
            ("name = \"mass\"", "name = \"run\"", "params[0].name"),
        ];
        for (from, to, field) in cases {
            let e = spec(&GOOD.replace(from, to)).expect_err(to).to_string();
            assert!(e.contains(field), "`{to}`: `{e}` should name `{field}`");
            assert!(!e.contains('\n'), "one line: {e}");
        }
    }
}
