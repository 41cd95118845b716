//! Flight configuration: built-in scenarios (DECISIONS.md section 5), a TOML
//! file and `--set key=value` overrides, merged in that order, then
//! deserialised once into typed values and validated. Every refusal names
//! the field by its dotted path; the binary turns it into exit code 2.

use std::fmt;
use std::path::{Path, PathBuf};

use controller::reference::Trajectory;
use controller::{ControllerConfig, ControllerKind};
use estimator::{EstimatorConfig, EstimatorKind};
use plant::PlantConfig;
use quad_common::{idx, ConfigError};
use serde::{Deserialize, Serialize};

/// The built-in scenarios of DECISIONS.md section 5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scenario {
    /// Paper Fig 5: 17 deg roll and pitch; hold level attitude and z = 0 (horizontal loop open); 5 s.
    A,
    /// Paper Figs 6-8: minimum-jerk tour (3,3,0) -> (7,7,5) in 8 s segments from t = 1 s; 60 s.
    B,
    /// Not in the paper: set-point step from (3,3,0) to (7,7,5) at t = 0; 30 s.
    C,
}

impl Scenario {
    pub const ALL: [Scenario; 3] = [Scenario::A, Scenario::B, Scenario::C];

    pub fn name(self) -> &'static str {
        match self {
            Scenario::A => "A",
            Scenario::B => "B",
            Scenario::C => "C",
        }
    }
}

impl std::str::FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "A" | "a" => Ok(Scenario::A),
            "B" | "b" => Ok(Scenario::B),
            "C" | "c" => Ok(Scenario::C),
            other => Err(format!("unknown scenario `{other}` (expected A, B or C)")),
        }
    }
}

/// Everything a flight needs, validated. The pipeline's own options live in
/// [`PipelineConfig`], which `sim` ignores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightConfig {
    /// Which built-in scenario the defaults came from.
    pub scenario: Scenario,
    /// The control law.
    pub controller: ControllerKind,
    /// The estimator; `None` picks the default for the controller
    /// (smo for nsmc, fd for smc, gyro for pid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<EstimatorKind>,
    /// Seed of the disturbance and measurement-noise generators.
    pub seed: u64,
    /// Flight duration [s].
    pub duration_s: f64,
    /// Control period [s] (DECISIONS section 1: 1 ms).
    pub dt_s: f64,
    /// Plant: physical parameters, integrator, noise, initial state.
    pub plant: PlantConfig,
    /// Observer gains.
    #[serde(default)]
    pub estimator: EstimatorConfig,
    /// Controller gains (NSMC/SMC and PID).
    #[serde(default)]
    pub control: ControllerConfig,
    /// Position reference.
    pub reference: Trajectory,
    /// Options of the multi-process pipeline (`launch`); `sim` ignores them.
    #[serde(default)]
    pub pipeline: PipelineConfig,
    /// Hot swap: switch to another control law during the flight.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swap: Option<SwapConfig>,
}

/// Switch the control law at a tick boundary (`--swap-controller-at S
/// --to KIND`, or `--to-cmd "PATH ARGS"` for an external controller).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwapConfig {
    /// When [s]; rounded to the nearest tick.
    pub at_s: f64,
    /// The built-in law flown from then on (with the same estimator).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<ControllerKind>,
    /// Or: this program (and arguments, split at whitespace), which must
    /// speak the stage protocol including the stand-by part (`launch` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to_cmd: Option<String>,
}

impl SwapConfig {
    /// The first tick flown by the new law.
    pub fn tick(&self, dt_s: f64) -> u64 {
        (self.at_s / dt_s).round() as u64
    }
}

/// What `launch` does when a stage process dies or hangs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FailurePolicy {
    /// Stop the run, keep the results up to the last completed tick, exit non-zero.
    #[default]
    Stop,
    /// Restart the stage processes from the last completed tick's snapshots and fly on.
    Restart,
}
/// Which core each process of the pipeline is pinned to, in the order
/// orchestrator, plant, estimator, controller. Written as a preset name or
/// as four comma-separated cores (`-` for "not pinned"), e.g. `0,1,1,1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Placement {
    pub cores: [Option<usize>; 4],
}

impl Placement {
    /// The named presets, as used by `orchestrator bench`.
    pub const PRESETS: [(&'static str, [Option<usize>; 4]); 4] = [
        ("one-core", [Some(0), Some(0), Some(0), Some(0)]),
        ("orch-alone", [Some(0), Some(1), Some(1), Some(1)]),
        ("alternate", [Some(0), Some(1), Some(0), Some(1)]),
        ("unpinned", [None, None, None, None]),
    ];

    /// The preset name, if this is one.
    pub fn preset_name(&self) -> Option<&'static str> {
        Self::PRESETS
            .iter()
            .find(|(_, c)| *c == self.cores)
            .map(|(n, _)| *n)
    }

    /// Highest core used.
    pub fn max_core(&self) -> Option<usize> {
        self.cores.iter().flatten().copied().max()
    }
}

impl Default for Placement {
    fn default() -> Self {
        Placement {
            cores: Self::PRESETS[0].1,
        }
    }
}

impl TryFrom<String> for Placement {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<Placement> for String {
    fn from(p: Placement) -> String {
        p.to_string()
    }
}

impl fmt::Display for Placement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(n) = self.preset_name() {
            return write!(f, "{n}");
        }
        let parts: Vec<String> = self
            .cores
            .iter()
            .map(|c| c.map_or("-".to_string(), |c| c.to_string()))
            .collect();
        write!(f, "{}", parts.join(","))
    }
}

impl std::str::FromStr for Placement {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if let Some((_, c)) = Self::PRESETS.iter().find(|(n, _)| *n == s) {
            return Ok(Placement { cores: *c });
        }
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != 4 {
            let names: Vec<&str> = Self::PRESETS.iter().map(|(n, _)| *n).collect();
            return Err(format!(
                "`{s}` is neither a preset ({}) nor four cores for orchestrator,plant,estimator,controller",
                names.join(", ")
            ));
        }
        let mut cores = [None; 4];
        for (i, p) in parts.iter().enumerate() {
            cores[i] = match *p {
                "-" => None,
                v => Some(
                    v.parse::<usize>()
                        .map_err(|_| format!("`{v}` is not a core number"))?,
                ),
            };
        }
        Ok(Placement { cores })
    }
}

/// Wait strategies as written in the config: one for every process
/// (`block`, `spin`, `hybrid`, `hybrid:<us>`), or four comma-separated, for
/// orchestrator, plant, estimator, controller (e.g. `spin,block,block,block`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Wait(pub [quad_wire::transport::WaitStrategy; 4]);

impl Wait {
    pub fn all(w: quad_wire::transport::WaitStrategy) -> Self {
        Wait([w; 4])
    }
}

impl TryFrom<String> for Wait {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::str::FromStr for Wait {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        match parts.len() {
            1 => Ok(Wait::all(parts[0].parse()?)),
            4 => {
                let mut w = [quad_wire::transport::WaitStrategy::Block; 4];
                for (i, p) in parts.iter().enumerate() {
                    w[i] = p.parse()?;
                }
                Ok(Wait(w))
            }
            _ => Err(format!(
                "`{s}`: give one wait strategy, or four (orchestrator,plant,estimator,controller)"
            )),
        }
    }
}

impl fmt::Display for Wait {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.iter().all(|w| *w == self.0[0]) {
            write!(f, "{}", self.0[0])
        } else {
            let v: Vec<String> = self.0.iter().map(|w| w.to_string()).collect();
            write!(f, "{}", v.join(","))
        }
    }
}

impl From<Wait> for String {
    fn from(w: Wait) -> String {
        w.to_string()
    }
}

/// The pipeline's own options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Cores of orchestrator, plant, estimator, controller.
    pub placement: Placement,
    /// How every process waits for its next sample.
    pub wait: Wait,
    /// Real-time tick rate [Hz]; absent: lockstep (next tick as soon as the last command arrives).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// How long the stages may take to start and connect [ms].
    pub connect_timeout_ms: u64,
    /// Deadline for one tick's chain (tick to command) before the run is
    /// declared failed [ms]: how long a hung stage goes unnoticed. A stage
    /// that dies is noticed within 10 ms regardless (its process status is
    /// polled). Default 500: a shared machine can stall a process for tens
    /// of milliseconds.
    pub tick_timeout_ms: u64,
    /// Real time: how long before each tick's deadline the orchestrator stops
    /// sleeping and spins, so that ticks start on time [us].
    pub rt_spin_us: u64,
    /// Folder holding the stage binaries; default: next to the orchestrator's executable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage_dir: Option<PathBuf>,
    /// Run this command (program and arguments, split at whitespace) as the
    /// controller process instead of the built-in one. It must speak the stage protocol.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_cmd: Option<String>,
    /// What to do when a stage process dies or hangs.
    pub on_stage_failure: FailurePolicy,
    /// With `restart`: how many restarts a run may take before it gives up.
    pub max_restarts: u32,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            placement: Placement::default(),
            wait: Wait::all(quad_wire::transport::WaitStrategy::Block),
            rate_hz: None,
            connect_timeout_ms: 5000,
            tick_timeout_ms: 500,
            stage_dir: None,
            controller_cmd: None,
            on_stage_failure: FailurePolicy::Stop,
            max_restarts: 3,
            rt_spin_us: 200,
        }
    }
}

/// Fastest real-time rate accepted [Hz]: a period below 50 us is shorter
/// than the chain's four hops plus compute on any machine this was measured
/// on (lockstep p50 about 20 us on a 2-core VM); use lockstep instead.
pub const MAX_RATE_HZ: f64 = 20_000.0;

impl PipelineConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some(r) = self.rate_hz {
            quad_common::validate::positive("rate_hz", r)?;
            if r > MAX_RATE_HZ {
                return Err(ConfigError::new(
                    "rate_hz",
                    format!("{r} Hz (period {:.1} us) is faster than the chain can run; at most {MAX_RATE_HZ} Hz, or leave it out for lockstep", 1e6 / r),
                ));
            }
        }
        if self.tick_timeout_ms == 0 {
            return Err(ConfigError::new("tick_timeout_ms", "must be > 0"));
        }
        if self.connect_timeout_ms == 0 {
            return Err(ConfigError::new("connect_timeout_ms", "must be > 0"));
        }
        if let Some(c) = &self.controller_cmd {
            if c.split_whitespace().next().is_none() {
                return Err(ConfigError::new("controller_cmd", "is empty"));
            }
        }
        Ok(())
    }
}

/// The default estimator for a controller (issue: smo for nsmc, fd for smc, gyro for pid).
pub fn default_observer(c: ControllerKind) -> EstimatorKind {
    match c {
        ControllerKind::Nsmc => EstimatorKind::Smo,
        ControllerKind::Smc => EstimatorKind::Fd,
        ControllerKind::Pid => EstimatorKind::Gyro,
    }
}

impl FlightConfig {
    /// The defaults of DECISIONS.md for a scenario.
    pub fn for_scenario(s: Scenario) -> Self {
        let mut plant = PlantConfig::default();
        let deg = std::f64::consts::PI / 180.0;
        let mut x0 = [0.0; 12];
        let (reference, duration_s) = match s {
            Scenario::A => {
                x0[idx::PHI] = 17.0 * deg;
                x0[idx::THETA] = 17.0 * deg;
                (
                    Trajectory::Hold {
                        pos: [0.0, 0.0, 0.0],
                    },
                    5.0,
                )
            }
            Scenario::B => {
                x0[idx::X] = 3.0;
                x0[idx::Y] = 3.0;
                (
                    Trajectory::MinJerk {
                        waypoints: vec![
                            [3.0, 3.0, 0.0],
                            [5.0, 3.0, 1.25],
                            [5.0, 5.0, 2.5],
                            [7.0, 5.0, 3.75],
                            [7.0, 7.0, 5.0],
                        ],
                        start_s: 1.0,
                        segment_s: 8.0,
                    },
                    60.0,
                )
            }
            Scenario::C => {
                x0[idx::X] = 3.0;
                x0[idx::Y] = 3.0;
                (
                    Trajectory::Step {
                        from: [3.0, 3.0, 0.0],
                        to: [7.0, 7.0, 5.0],
                        at_s: 0.0,
                    },
                    30.0,
                )
            }
        };
        plant.initial_state = x0;
        // A is the paper's attitude stabilisation (Fig 5): level attitude, no horizontal loop.
        let control = ControllerConfig {
            horizontal_loop: s != Scenario::A,
            ..ControllerConfig::default()
        };
        FlightConfig {
            scenario: s,
            controller: ControllerKind::Nsmc,
            observer: None,
            seed: 1,
            duration_s,
            dt_s: 1e-3,
            plant,
            estimator: EstimatorConfig::default(),
            control,
            reference,
            pipeline: PipelineConfig::default(),
            swap: None,
        }
    }

    /// The estimator actually used.
    pub fn observer_kind(&self) -> EstimatorKind {
        self.observer
            .unwrap_or_else(|| default_observer(self.controller))
    }

    /// Number of control ticks in the flight.
    pub fn ticks(&self) -> u64 {
        (self.duration_s / self.dt_s).round() as u64
    }

    /// Refuse values that cannot fly, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        quad_common::validate::positive("dt_s", self.dt_s)?;
        if self.dt_s > 0.1 {
            return Err(ConfigError::new(
                "dt_s",
                format!("must be at most 0.1 s, got {}", self.dt_s),
            ));
        }
        quad_common::validate::positive("duration_s", self.duration_s)?;
        let ticks = self.duration_s / self.dt_s;
        if ticks > 1.0e9 {
            return Err(ConfigError::new(
                "duration_s",
                format!("gives {ticks:.0} ticks; at most 1e9"),
            ));
        }
        if ticks < 1.0 {
            return Err(ConfigError::new(
                "duration_s",
                "is shorter than one tick (dt_s)",
            ));
        }
        self.plant.validate().map_err(|e| e.within("plant"))?;
        self.estimator
            .validate()
            .map_err(|e| e.within("estimator"))?;
        self.control.validate().map_err(|e| e.within("control"))?;
        self.reference
            .validate()
            .map_err(|e| e.within("reference"))?;
        self.pipeline.validate().map_err(|e| e.within("pipeline"))?;
        if let Some(sw) = &self.swap {
            quad_common::validate::positive("swap.at_s", sw.at_s)?;
            if sw.tick(self.dt_s) < 1 {
                return Err(ConfigError::new(
                    "swap.at_s",
                    "must be at least one tick (dt_s) into the flight",
                ));
            }
            if sw.at_s >= self.duration_s {
                return Err(ConfigError::new(
                    "swap.at_s",
                    format!(
                        "{} s is not within the flight (duration_s = {})",
                        sw.at_s, self.duration_s
                    ),
                ));
            }
            if self.pipeline.controller_cmd.is_some() {
                return Err(ConfigError::new(
                    "swap",
                    "cannot hot-swap away from an external controller (pipeline.controller_cmd)",
                ));
            }
            match (&sw.to, &sw.to_cmd) {
                (Some(_), None) => {}
                (None, Some(c)) if c.split_whitespace().next().is_some() => {}
                (None, Some(_)) => return Err(ConfigError::new("swap.to_cmd", "is empty")),
                _ => return Err(ConfigError::new("swap", "give exactly one of `to` (a built-in law) and `to_cmd` (an external controller)")),
            }
        }
        Ok(())
    }
}

/// What the command line says about the config, before merging.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub scenario: Option<Scenario>,
    pub config_file: Option<PathBuf>,
    /// `(dotted.key, value)` pairs, applied in order after the file. The
    /// named options of `sim` (`--controller`, `--seed`, ...) come first.
    pub sets: Vec<(String, String)>,
}

/// Why a config could not be loaded. Its `Display` is the one-line message
/// the user sees.
#[derive(Debug)]
pub enum LoadError {
    Io { path: PathBuf, err: std::io::Error },
    Parse { path: PathBuf, msg: String },
    Set { arg: String, msg: String },
    Field(ConfigError),
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LoadError::Io { path, err } => {
                write!(f, "cannot read config file {}: {err}", path.display())
            }
            LoadError::Parse { path, msg } => {
                write!(
                    f,
                    "config file {} is not valid TOML: {}",
                    path.display(),
                    one_line(msg)
                )
            }
            LoadError::Set { arg, msg } => write!(f, "bad --set `{arg}`: {msg}"),
            LoadError::Field(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LoadError {}

impl From<ConfigError> for LoadError {
    fn from(e: ConfigError) -> Self {
        LoadError::Field(e)
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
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

/// Merge the scenario defaults, the file and the overrides; deserialise; validate.
pub fn load(o: &Overrides) -> Result<FlightConfig, LoadError> {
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
    let base = FlightConfig::for_scenario(scenario);
    let mut merged = match toml::Value::try_from(&base) {
        Ok(toml::Value::Table(t)) => t,
        Ok(_) | Err(_) => {
            return Err(LoadError::Field(ConfigError::new(
                "<defaults>",
                "could not be represented as TOML",
            )))
        }
    };
    if let Some(t) = file_table {
        merge(&mut merged, t);
    }
    for (k, v) in &o.sets {
        set_path(&mut merged, k, parse_value(v)).map_err(|msg| LoadError::Set {
            arg: format!("{k}={v}"),
            msg,
        })?;
    }
    merged.insert(
        "scenario".into(),
        toml::Value::String(scenario.name().into()),
    );
    let cfg: FlightConfig = from_table(merged)?;
    cfg.validate()?;
    Ok(cfg)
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

fn set_path(t: &mut toml::Table, key: &str, v: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("empty key segment".into());
    }
    let mut cur = t;
    for (i, p) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(format!("`{}` is not a table", parts[..=i].join("."))),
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
        ];
        for (s, field) in cases {
            let e = load(&sets(s)).expect_err("must refuse").to_string();
            assert!(e.contains(field), "{s:?}: `{e}` should name `{field}`");
        }
    }

    #[test]
    fn scenario_from_set() {
        assert_eq!(
            load(&sets(&["scenario=A"])).expect("load").scenario,
            Scenario::A
        );
    }
}
