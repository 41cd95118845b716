//! The sweep spec (`sweeps/*.toml`): base scenarios, the compared
//! controllers, the number of runs, the base seed and the distributions of
//! the drawn config keys. Read in two steps: serde into the raw tables
//! (unknown fields refused, the field named by its path through
//! `serde_path_to_error`), then `Spec::from_raw` checks each value and
//! builds the typed spec. A parameter's fields are those of one table,
//! `TARGET_FIELDS` and its distribution's row of `DIST_FIELDS`: any
//! other is refused. Every refusal is one [`SpecError`] line naming the
//! field (`params[2].high`, `controllers[0].controller`); `main` exits 2.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use quad_flight::config::Scenario;

/// A spec that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The spec file could not be read.
    #[error("cannot read sweep spec {}: {err}", path.display())]
    Io {
        /// The spec file.
        path: PathBuf,
        /// Why it could not be read.
        #[source]
        err: std::io::Error,
    },
    /// The spec is not TOML.
    #[error("sweep spec {}: not valid TOML: {}", path.display(), quad_flight::config::error::one_line(msg))]
    Parse {
        /// The spec file.
        path: PathBuf,
        /// What the TOML parser said.
        msg: String,
    },
    /// A value refused, named by its path in the spec.
    #[error("invalid sweep spec: `{field}` {msg}")]
    Field {
        /// Its path in the spec (`params[2].low`).
        field: String,
        /// What is wrong with it.
        msg: String,
    },
}

impl SpecError {
    /// The value at `field` refused for `msg`.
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
    params: Vec<toml::Table>,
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

/// A `[[params]]` entry as written. Its table is checked against
/// [`TARGET_FIELDS`] and [`DIST_FIELDS`] before these fields are read.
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
    dist: DistKind,
    low: Option<f64>,
    high: Option<f64>,
    mean: Option<f64>,
    std: Option<f64>,
    min: Option<f64>,
    max: Option<f64>,
    values: Option<Vec<toml::Value>>,
}

/// A parameter's distribution, as its `dist` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum DistKind {
    Uniform,
    Normal,
    Choice,
}

impl DistKind {
    fn name(self) -> &'static str {
        match self {
            DistKind::Uniform => "uniform",
            DistKind::Normal => "normal",
            DistKind::Choice => "choice",
        }
    }
}

/// The fields of every parameter, whatever its distribution: what is set
/// (`key`/`keys`, `index`, `relative`), the column `name` and the `dist`.
const TARGET_FIELDS: &[&str] = &["name", "key", "keys", "index", "relative", "dist"];

/// The fields of each distribution. With [`TARGET_FIELDS`], the one table
/// a parameter's fields are checked against: any other field is refused.
const DIST_FIELDS: &[(DistKind, &[&str])] = &[
    (DistKind::Uniform, &["low", "high"]),
    (DistKind::Normal, &["mean", "std", "min", "max"]),
    (DistKind::Choice, &["values"]),
];

/// When a run counts as a success (on top of flying the whole duration).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Success {
    /// Regulation scenarios (A, C): both roll and pitch inside the 2 % band
    /// for good by this time \[s\].
    pub settle_within_s: f64,
    /// Tracking scenarios (B): RMS position error at most this \[m\] (the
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
    Uniform {
        /// The lower bound (drawn).
        low: f64,
        /// The upper bound (never drawn).
        high: f64,
    },
    /// Normal, clipped to `[min, max]` (each optional).
    Normal {
        /// The mean.
        mean: f64,
        /// The standard deviation.
        std: f64,
        /// The clip range's lower end (-infinity without one).
        min: f64,
        /// The clip range's upper end (infinity without one).
        max: f64,
    },
    /// One of the values, each equally likely (TOML literals).
    Choice {
        /// The values.
        values: Vec<toml::Value>,
    },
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
    /// How its value is drawn.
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
    /// Its control law (`nsmc`, `smc`, `pid`).
    pub controller: String,
    /// Its observer (`smo`, `fd`, `gyro`).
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
    /// The scenarios flown, in spec order.
    pub scenarios: Vec<Scenario>,
    /// Fixed overrides for every run, as `--set` text.
    pub sets: Vec<(String, String)>,
    /// The compared controllers (the spec's `[[controllers]]`), in order.
    pub variants: Vec<Variant>,
    /// The drawn parameters, in order.
    pub params: Vec<Param>,
    /// When a run counts as a success.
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
        Spec::from_raw(deserialize_at(toml::Value::Table(t), "")?)
    }

    fn from_raw(r: RawSpec) -> Result<Spec, SpecError> {
        if r.runs == 0 || r.runs > MAX_RUNS {
            return Err(SpecError::field("runs", format!("must be 1..={MAX_RUNS}")));
        }
        let s = r.success;
        for (field, v) in [
            ("success.settle_within_s", s.settle_within_s),
            ("success.max_pos_rms_m", s.max_pos_rms_m),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(SpecError::field(field, "must be positive"));
            }
        }
        Ok(Spec {
            runs: r.runs,
            seed: r.seed,
            scenarios: scenarios(&r.scenarios)?,
            sets: sets_text(&r.set, "set")?,
            variants: variants(&r.controllers)?,
            params: params(&r.params)?,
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

/// The keys a spec may hold, as its checks know them (for the reference,
/// docs/reference/sweep-spec.md).
pub struct SpecKeys {
    /// The fields serde takes for the spec, its `[[controllers]]` and
    /// `[success]` (a `[[params]]` entry is a table to serde).
    pub fields: Vec<quad_flight::config::keys::Field>,
    /// The fields of every parameter (`TARGET_FIELDS`).
    pub param_fields: &'static [&'static str],
    /// The fields of each distribution, by its `dist` name (`DIST_FIELDS`).
    pub dist_fields: Vec<(&'static str, &'static [&'static str])>,
}

/// The keys of a spec, read from the definitions and tables its checks use.
pub fn keys() -> SpecKeys {
    let sample = toml::Value::Table(toml::Table::new());
    SpecKeys {
        fields: quad_flight::config::keys::trace::<RawSpec>(&sample),
        param_fields: TARGET_FIELDS,
        dist_fields: DIST_FIELDS.iter().map(|(k, f)| (k.name(), *f)).collect(),
    }
}

/// Column names a parameter cannot take.
pub const RESERVED: &[&str] = &[
    "run",
    "scenario",
    "controller",
    "observer",
    "controller_name",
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

/// Deserialise `v` into `T`, a refusal naming its field by its path below
/// `prefix` (`params[2]` + `.low`; the root is `<root>`).
fn deserialize_at<T: serde::de::DeserializeOwned>(
    v: toml::Value,
    prefix: &str,
) -> Result<T, SpecError> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = match (prefix, e.path().to_string()) {
            ("", p) if p == "." => "<root>".to_string(),
            (pre, p) if p == "." => pre.to_string(),
            ("", p) => p,
            (pre, p) => format!("{pre}.{p}"),
        };
        SpecError::field(
            path,
            quad_flight::config::error::one_line(&e.into_inner().to_string()),
        )
    })
}

fn scenarios(names: &[String]) -> Result<Vec<Scenario>, SpecError> {
    if names.is_empty() {
        return Err(SpecError::field("scenarios", "is empty"));
    }
    let mut scenarios = Vec::new();
    for (i, s) in names.iter().enumerate() {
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
    Ok(scenarios)
}

fn variants(controllers: &[RawController]) -> Result<Vec<Variant>, SpecError> {
    if controllers.is_empty() {
        return Err(SpecError::field("controllers", "is empty"));
    }
    let mut variants: Vec<Variant> = Vec::new();
    for (i, c) in controllers.iter().enumerate() {
        let v = variant(c, i)?;
        if variants.iter().any(|w| w.name == v.name) {
            return Err(SpecError::field(
                format!("controllers[{i}].name"),
                format!("`{}` is used twice", v.name),
            ));
        }
        variants.push(v);
    }
    Ok(variants)
}

fn params(tables: &[toml::Table]) -> Result<Vec<Param>, SpecError> {
    let mut params: Vec<Param> = Vec::new();
    for (i, t) in tables.iter().enumerate() {
        let p = param(t, i)?;
        if params.iter().any(|q| q.name == p.name) || RESERVED.contains(&p.name.as_str()) {
            return Err(SpecError::field(
                format!("params[{i}].name"),
                format!("`{}` is used twice or is a column of its own", p.name),
            ));
        }
        params.push(p);
    }
    Ok(params)
}

/// Parameter `i` of the spec, from its table.
fn param(t: &toml::Table, i: usize) -> Result<Param, SpecError> {
    let at = format!("params[{i}]");
    let f = |k: &str| format!("{at}.{k}");
    let p: RawParam = deserialize_at(toml::Value::Table(t.clone()), &at)?;
    check_fields(t, p.dist, &at)?;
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
    let out = Param {
        name: p.name.clone(),
        keys: param_keys(&p, &at)?,
        index: p.index,
        relative: p.relative,
        dist: dist(&p, &at)?,
    };
    if out.relative && !out.is_numeric() {
        return Err(SpecError::field(f("relative"), "needs numeric values"));
    }
    Ok(out)
}

/// Refuse every field of `t` that is neither a target field nor one of
/// distribution `kind`'s (per [`TARGET_FIELDS`] and [`DIST_FIELDS`]).
fn check_fields(t: &toml::Table, kind: DistKind, at: &str) -> Result<(), SpecError> {
    let own: &[&str] = DIST_FIELDS
        .iter()
        .find(|(k, _)| *k == kind)
        .map_or(&[], |(_, fields)| fields);
    match t
        .keys()
        .find(|k| !TARGET_FIELDS.contains(&k.as_str()) && !own.contains(&k.as_str()))
    {
        None => Ok(()),
        Some(k) => Err(SpecError::field(
            format!("{at}.{k}"),
            format!(
                "is not a field of a `{}` parameter (its own are {})",
                kind.name(),
                own.join(", ")
            ),
        )),
    }
}

/// The config keys a parameter sets: exactly one of `key` and `keys`.
fn param_keys(p: &RawParam, at: &str) -> Result<Vec<String>, SpecError> {
    let keys = match (&p.key, &p.keys) {
        (Some(k), None) => vec![k.clone()],
        (None, Some(ks)) if !ks.is_empty() => ks.clone(),
        _ => {
            return Err(SpecError::field(
                format!("{at}.key"),
                "give exactly one of `key` and `keys` (non-empty)",
            ))
        }
    };
    for (j, k) in keys.iter().enumerate() {
        if k.split('.').any(|s| s.is_empty()) || k.contains(char::is_whitespace) {
            return Err(SpecError::field(
                format!("{at}.keys[{j}]"),
                format!("`{k}` is not a config key"),
            ));
        }
    }
    Ok(keys)
}

/// The distribution of a parameter whose fields passed [`check_fields`].
fn dist(p: &RawParam, at: &str) -> Result<Dist, SpecError> {
    let f = |k: &str| format!("{at}.{k}");
    let num = |k: &str, v: Option<f64>| -> Result<f64, SpecError> {
        match v {
            Some(x) if x.is_finite() => Ok(x),
            Some(_) => Err(SpecError::field(f(k), "must be finite")),
            None => Err(SpecError::field(
                f(k),
                format!("is needed by dist = \"{}\"", p.dist.name()),
            )),
        }
    };
    match p.dist {
        DistKind::Uniform => {
            let (low, high) = (num("low", p.low)?, num("high", p.high)?);
            if low >= high {
                return Err(SpecError::field(
                    f("high"),
                    format!("must be greater than low ({low})"),
                ));
            }
            Ok(Dist::Uniform { low, high })
        }
        DistKind::Normal => normal(num("mean", p.mean)?, num("std", p.std)?, p, &f),
        DistKind::Choice => match &p.values {
            Some(v) if !v.is_empty() => Ok(Dist::Choice { values: v.clone() }),
            _ => Err(SpecError::field(
                f("values"),
                "is needed (non-empty) by dist = \"choice\"",
            )),
        },
    }
}

/// A normal distribution clipped to `[min, max]` (each optional), with
/// its mean inside: a mean outside would make every draw the bound.
fn normal(
    mean: f64,
    std: f64,
    p: &RawParam,
    f: &dyn Fn(&str) -> String,
) -> Result<Dist, SpecError> {
    if std <= 0.0 {
        return Err(SpecError::field(f("std"), "must be positive"));
    }
    let min = p.min.unwrap_or(f64::NEG_INFINITY);
    let max = p.max.unwrap_or(f64::INFINITY);
    if min.is_nan() || max.is_nan() || min >= max {
        return Err(SpecError::field(f("max"), "must be greater than min"));
    }
    if !(min..=max).contains(&mean) {
        return Err(SpecError::field(
            f("mean"),
            format!("({mean}) lies outside the clip range [{min}, {max}]"),
        ));
    }
    Ok(Dist::Normal {
        mean,
        std,
        min,
        max,
    })
}

#[cfg(test)]
#[path = "spec_tests.rs"]
mod tests;
