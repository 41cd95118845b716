//! Loading: the scenario's defaults, a TOML file, the named command-line
//! options and `--set key=value` overrides, merged as TOML tables in that
//! order, then deserialised once (with `serde_path_to_error`, so that a
//! refusal names the field by its dotted path) and validated.

use std::path::{Path, PathBuf};

use quad_common::scenario::Scenario;
use quad_common::wait::WaitStrategy;
use quad_common::ConfigError;
use serde::Serialize;

use super::error::one_line;
use super::{FlightConfig, LoadError, Wait};

/// Typed config values set by named command-line options (`--controller`,
/// `--seed`, `--placement`, ...): `(dotted.key, value)` pairs, each value
/// serialised with serde into a [`toml::Value`] (never formatted as text and
/// parsed again). Applied after the file and before the `--set` list.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Named(pub Vec<(&'static str, toml::Value)>);

impl Named {
    /// Set `key` (a dotted path such as `pipeline.rate_hz`) to `v`.
    pub fn set<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), LoadError> {
        let value = toml::Value::try_from(v)
            .map_err(|e| ConfigError::new(key, one_line(&e.to_string())))?;
        self.0.push((key, value));
        Ok(())
    }

    /// Set `key` to `v` if there is one.
    pub fn set_opt<T: Serialize>(
        &mut self,
        key: &'static str,
        v: Option<&T>,
    ) -> Result<(), LoadError> {
        match v {
            Some(v) => self.set(key, v),
            None => Ok(()),
        }
    }
}

/// What the command line says about the config, before merging.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// The built-in scenario of `--scenario`, which supplies the defaults.
    pub scenario: Option<Scenario>,
    /// The `--config` TOML file, merged over the defaults.
    pub config_file: Option<PathBuf>,
    /// `(dotted.key, value)` pairs, applied in order after the file. The
    /// named options of `sim` (`--controller`, `--seed`, ...) come first.
    pub sets: Vec<(String, String)>,
}

/// Split `key=value`.
pub fn parse_set(arg: &str) -> Result<(String, String), LoadError> {
    match arg.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.trim().to_string())),
        _ => Err(LoadError::Set {
            arg: arg.to_string(),
            msg: "expected KEY=VALUE".into(),
        }),
    }
}

/// Merge the scenario defaults, the file and the `--set` overrides;
/// deserialise; validate. Same as [`load_with`] without named options.
pub fn load(o: &Overrides) -> Result<FlightConfig, LoadError> {
    load_with(o, &Named::default())
}

/// Merge, in this order (a later layer wins): the scenario's defaults, the
/// file, the named options, the `--set` list; deserialise once; validate.
///
/// The scenario itself comes from `o.scenario`, else the last `scenario`
/// in `--set`, else the file's `scenario`, else B.
pub fn load_with(o: &Overrides, named: &Named) -> Result<FlightConfig, LoadError> {
    let file_table = match &o.config_file {
        Some(p) => Some(read_table(p)?),
        None => None,
    };
    // Which scenario supplies the defaults: --scenario, else a `scenario` set, else the file, else B.
    let mut scenario = o.scenario;
    if scenario.is_none() {
        if let Some((k, v)) = o.sets.iter().rev().find(|(k, _)| k == "scenario") {
            scenario = Some(v.trim_matches('"').parse().map_err(|msg| LoadError::Set {
                arg: format!("{k}={v}"),
                msg,
            })?);
        }
    }
    if scenario.is_none() {
        if let Some(v) = file_table.as_ref().and_then(|t| t.get("scenario")) {
            let s = v
                .as_str()
                .ok_or_else(|| ConfigError::new("scenario", "must be a string: A, B or C"))?;
            scenario = Some(
                s.parse()
                    .map_err(|m: String| ConfigError::new("scenario", m))?,
            );
        }
    }
    let scenario = scenario.unwrap_or(Scenario::B);
    let wait_given = file_table
        .as_ref()
        .and_then(|t| t.get("pipeline"))
        .and_then(|p| p.get("wait"))
        .is_some()
        || named.0.iter().any(|(k, _)| *k == "pipeline.wait")
        || o.sets.iter().any(|(k, _)| k == "pipeline.wait");
    let mut merged = defaults_table(scenario)?;
    if let Some(t) = file_table {
        merge(&mut merged, t);
    }
    for (k, v) in &named.0 {
        set_path(&mut merged, k, v.clone()).map_err(|e| ConfigError::new(*k, e.to_string()))?;
    }
    for (k, v) in &o.sets {
        set_path(&mut merged, k, parse_value(v)).map_err(|e| LoadError::Set {
            arg: format!("{k}={v}"),
            msg: e.to_string(),
        })?;
    }
    merged.insert(
        "scenario".into(),
        toml::Value::String(scenario.name().into()),
    );
    let mut cfg: FlightConfig = from_table(merged)?;
    if !wait_given && cfg.pipeline.rate_hz.is_some() {
        // Real time: the processes sleep between ticks unless told otherwise.
        // The lockstep default (yield) keeps a core busy for the whole run; at
        // a fixed rate that buys nothing between ticks and, on this VM,
        // yielding stages ended real-time runs on the tick timeout during
        // machine stalls. `ahead` sleeps too, but wakes shortly before each
        // sample is due and polls for it, so that a hop is not a wake-up from
        // idle (several times a polled hop: see the performance chapter).
        cfg.pipeline.wait = Wait::all(WaitStrategy::Ahead {
            lead_ns: 0,
            period_ns: 0,
        });
    }
    cfg.validate()?;
    Ok(cfg)
}

/// The scenario's defaults as a TOML table, the bottom layer of the merge.
fn defaults_table(scenario: Scenario) -> Result<toml::Table, LoadError> {
    match toml::Value::try_from(FlightConfig::for_scenario(scenario)) {
        Ok(toml::Value::Table(t)) => Ok(t),
        Ok(_) | Err(_) => Err(LoadError::Field(ConfigError::new(
            "<defaults>",
            "could not be represented as TOML",
        ))),
    }
}

/// Deserialise a merged table, naming the field on failure.
fn from_table(t: toml::Table) -> Result<FlightConfig, LoadError> {
    let v = toml::Value::Table(t);
    serde_path_to_error::deserialize::<_, FlightConfig>(v).map_err(|e| {
        let path = e.path().to_string();
        let inner = one_line(&e.into_inner().to_string());
        LoadError::Field(ConfigError::new(
            if path == "." {
                "<root>".to_string()
            } else {
                path
            },
            inner,
        ))
    })
}

fn read_table(p: &Path) -> Result<toml::Table, LoadError> {
    let text = std::fs::read_to_string(p).map_err(|err| LoadError::Io {
        path: p.to_path_buf(),
        err,
    })?;
    text.parse::<toml::Table>().map_err(|e| LoadError::Parse {
        path: p.to_path_buf(),
        msg: e.to_string(),
    })
}

/// A `--set` value: a TOML literal if it parses as one (`1`, `2.5`, `true`,
/// `[1, 2]`, `"s"`), else a bare string (`nsmc`).
fn parse_value(v: &str) -> toml::Value {
    match format!("v = {v}").parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(v.to_string())),
        Err(_) => toml::Value::String(v.to_string()),
    }
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Why a dotted key cannot be set in the merged table.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
enum SetPathError {
    /// `a..b`, `.a`, `a.`.
    #[error("empty key segment")]
    EmptySegment,
    /// A segment before the last one holds a value, not a table.
    #[error("`{0}` is not a table")]
    NotATable(String),
}

/// Set the dotted `key` of `t` to `v` (tables merged, anything else replaced).
fn set_path(t: &mut toml::Table, key: &str, v: toml::Value) -> Result<(), SetPathError> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(SetPathError::EmptySegment);
    }
    let mut cur = t;
    for (i, p) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(SetPathError::NotATable(parts[..=i].join("."))),
        };
    }
    let last = parts[parts.len() - 1];
    match (cur.get_mut(last), v) {
        (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
        (_, v) => {
            cur.insert(last.to_string(), v);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_controller::ControllerKind;
    use quad_estimator::EstimatorKind;

    fn sets(v: &[&str]) -> Overrides {
        Overrides {
            sets: v.iter().map(|s| parse_set(s).expect("test set")).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn defaults_validate_for_every_scenario() {
        for s in Scenario::ALL {
            FlightConfig::for_scenario(s)
                .validate()
                .expect("defaults are valid");
            let o = Overrides {
                scenario: Some(s),
                ..Default::default()
            };
            assert_eq!(load(&o).expect("load").scenario, s);
        }
    }

    #[test]
    fn set_overrides_a_nested_value() {
        let c = load(&sets(&[
            "plant.params.mass_kg=0.5",
            "seed=7",
            "controller=pid",
        ]))
        .expect("load");
        assert_eq!(c.plant.params.mass_kg, 0.5);
        assert_eq!(c.seed, 7);
        assert_eq!(c.controller, ControllerKind::Pid);
        assert_eq!(c.observer_kind(), EstimatorKind::Gyro);
    }

    #[test]
    fn refusals_name_the_field() {
        let cases: &[(&[&str], &str)] = &[
            (&["plant.params.mass_kg=-1"], "plant.params.mass_kg"),
            (&["dt_s=0"], "dt_s"),
            (&["plant.params.mass_kg=nan"], "plant.params.mass_kg"),
            (&["plant.params.massx=1"], "massx"),
            (&["seed=\"x\""], "seed"),
            (&["controller=foo"], "controller"),
            (&["pipeline.max_miss_rate=1.5"], "pipeline.max_miss_rate"),
            (&["pipeline.max_miss_rate=-0.1"], "pipeline.max_miss_rate"),
            (&["pipeline.max_miss_rate=nan"], "pipeline.max_miss_rate"),
        ];
        for (s, field) in cases {
            let e = load(&sets(s)).expect_err("must refuse").to_string();
            assert!(e.contains(field), "{s:?}: `{e}` should name `{field}`");
        }
    }

    #[test]
    fn max_miss_rate_defaults_to_one_percent_and_takes_a_fraction() {
        assert_eq!(load(&sets(&[])).expect("load").pipeline.max_miss_rate, 0.01);
        let c = load(&sets(&["pipeline.max_miss_rate=0"])).expect("load");
        assert_eq!(c.pipeline.max_miss_rate, 0.0);
    }

    #[test]
    fn a_key_through_a_value_or_with_an_empty_segment_is_refused() {
        for (set, msg) in [
            ("seed.x=1", "bad --set `seed.x=1`: `seed` is not a table"),
            (
                "plant..mass_kg=1",
                "bad --set `plant..mass_kg=1`: empty key segment",
            ),
        ] {
            let e = load(&sets(&[set])).expect_err("refused").to_string();
            assert_eq!(e, msg);
        }
    }

    #[test]
    fn scenario_from_set() {
        assert_eq!(
            load(&sets(&["scenario=A"])).expect("load").scenario,
            Scenario::A
        );
    }

    #[test]
    fn real_time_waits_ahead_unless_told_and_lockstep_refuses_ahead() {
        let rt = load(&sets(&["pipeline.rate_hz=1000"])).expect("load");
        assert!(
            rt.pipeline.wait.0.iter().all(|w| w.is_ahead()),
            "{}",
            rt.pipeline.wait
        );
        let told =
            load(&sets(&["pipeline.rate_hz=1000", "pipeline.wait=\"block\""])).expect("load");
        assert_eq!(told.pipeline.wait, Wait::all(WaitStrategy::Block));
        let lockstep = load(&sets(&[])).expect("load");
        assert_eq!(lockstep.pipeline.wait, Wait::all(WaitStrategy::Yield));
        let e = load(&sets(&["pipeline.wait=\"ahead\""]))
            .expect_err("refused")
            .to_string();
        assert!(e.contains("pipeline.wait") && e.contains("rate_hz"), "{e}");
    }
}
