//! The flight: [`FlightConfig`] (everything `sim` and `launch` fly, built
//! from a catalog scenario), the hot swap and the checks across fields.

use quad_common::scenario::Scenario;
use quad_common::ConfigError;
use quad_controller::reference::Trajectory;
use quad_controller::{ControllerConfig, ControllerKind};
use quad_estimator::{EstimatorConfig, EstimatorKind};
use quad_plant::PlantConfig;
use serde::{Deserialize, Serialize};

use super::{EventChoice, PipelineConfig};
use quad_common::wait::WakeEvent;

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
    /// Flight duration \[s\].
    pub duration_s: f64,
    /// Control period \[s\] (docs/decisions.md I1: 1 ms).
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
    /// What `sim` and `launch` record besides `trajectory.csv`.
    #[serde(default)]
    pub record: RecordConfig,
}

/// The optional outputs of the flight record (`record.*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// Write `flight.mcap` (every stream, one JSON message per tick; see
    /// `quad_record::mcap`). `--no-mcap` sets it to false.
    #[serde(default = "yes")]
    pub mcap: bool,
}

fn yes() -> bool {
    true
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig { mcap: true }
    }
}

/// Switch the control law at a tick boundary (`--swap-controller-at S
/// --to KIND`, or `--to-cmd "PATH ARGS"` for an external controller).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwapConfig {
    /// When \[s\]; rounded to the nearest tick.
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

    /// What the flight swaps to, as reports name it: the built-in law's
    /// config name, or the external controller's command.
    pub fn to_label(&self) -> String {
        match (&self.to_cmd, self.to) {
            (Some(cmd), _) => cmd.clone(),
            (None, Some(law)) => law_name(law).to_string(),
            (None, None) => "nothing".to_string(),
        }
    }

    /// The swap lies within a flight of `duration_s` \[s\] at `dt_s` \[s\] per
    /// tick and names exactly one target; field names are `swap.*`.
    pub fn validate(&self, dt_s: f64, duration_s: f64) -> Result<(), ConfigError> {
        quad_common::validate::positive("swap.at_s", self.at_s)?;
        if self.tick(dt_s) < 1 {
            return Err(ConfigError::new(
                "swap.at_s",
                "must be at least one tick (dt_s) into the flight",
            ));
        }
        if self.at_s >= duration_s {
            return Err(ConfigError::new(
                "swap.at_s",
                format!(
                    "{} s is not within the flight (duration_s = {duration_s})",
                    self.at_s
                ),
            ));
        }
        match (&self.to, &self.to_cmd) {
            (Some(_), None) => Ok(()),
            (None, Some(c)) if c.split_whitespace().next().is_some() => Ok(()),
            (None, Some(_)) => Err(ConfigError::new("swap.to_cmd", "is empty")),
            _ => Err(ConfigError::new(
                "swap",
                "give exactly one of `to` (a built-in law) and `to_cmd` (an external controller)",
            )),
        }
    }
}

/// A built-in law by its config name (`nsmc`, `smc`, `pid`).
pub fn law_name(c: ControllerKind) -> &'static str {
    match c {
        ControllerKind::Nsmc => "nsmc",
        ControllerKind::Smc => "smc",
        ControllerKind::Pid => "pid",
    }
}

/// The default estimator for a controller (smo for nsmc, fd for smc, gyro for pid).
pub fn default_observer(c: ControllerKind) -> EstimatorKind {
    match c {
        ControllerKind::Nsmc => EstimatorKind::Smo,
        ControllerKind::Smc => EstimatorKind::Fd,
        ControllerKind::Pid => EstimatorKind::Gyro,
    }
}

impl FlightConfig {
    /// Whether a stage is an outside program (`pipeline.controller_cmd`,
    /// `swap.to_cmd`: possibly Python), which speaks only iceoryx2's default
    /// event and the waits every SDK knows (not `ahead`).
    pub fn has_outside_stage(&self) -> bool {
        self.pipeline.controller_cmd.is_some()
            || self.swap.as_ref().is_some_and(|s| s.to_cmd.is_some())
    }

    /// The run's wake-up event and why: `pipeline.event` as written, or for
    /// `auto` the futex event unless a stage is an outside program
    /// (`pipeline.controller_cmd`, `swap.to_cmd`: possibly Python, whose
    /// iceoryx2 bindings speak only the socket event).
    pub fn wake_event(&self) -> (WakeEvent, &'static str) {
        match (self.pipeline.event, self.has_outside_stage()) {
            (EventChoice::Fixed(e), _) => (e, "pipeline.event"),
            (EventChoice::Auto, true) => (
                WakeEvent::Socket,
                "auto: an outside stage (controller_cmd or swap.to_cmd) speaks iceoryx2's default event",
            ),
            (EventChoice::Auto, false) => (
                WakeEvent::Futex,
                "auto: every stage is one of this project's programs",
            ),
        }
    }

    /// The defaults of docs/decisions.md for a scenario: its catalog data
    /// (`quad_common::scenario`, docs/decisions.md SC-A..SC-C) over the default
    /// model, gains and pipeline options.
    pub fn for_scenario(s: Scenario) -> Self {
        let spec = s.spec();
        let plant = PlantConfig {
            initial_state: spec.initial_state,
            ..PlantConfig::default()
        };
        let control = ControllerConfig {
            horizontal_loop: spec.horizontal_loop,
            ..ControllerConfig::default()
        };
        FlightConfig {
            scenario: s,
            controller: ControllerKind::Nsmc,
            observer: None,
            seed: 1,
            duration_s: spec.duration_s,
            dt_s: 1e-3,
            plant,
            estimator: EstimatorConfig::default(),
            control,
            reference: Trajectory::from(spec.reference),
            pipeline: PipelineConfig::default(),
            swap: None,
            record: RecordConfig::default(),
        }
    }

    /// The estimator actually used.
    pub fn observer_kind(&self) -> EstimatorKind {
        self.observer
            .unwrap_or_else(|| default_observer(self.controller))
    }

    /// The controller as reports name it: the built-in law's config name
    /// (`nsmc`, `smc`, `pid`), or the command of an external controller
    /// (`pipeline.controller_cmd`), which is what flies then.
    pub fn controller_label(&self) -> String {
        match &self.pipeline.controller_cmd {
            Some(cmd) => cmd.clone(),
            None => law_name(self.controller).to_string(),
        }
    }

    /// The estimator actually used, by its config name (`smo`, `fd`, `gyro`).
    pub fn observer_label(&self) -> &'static str {
        match self.observer_kind() {
            EstimatorKind::Smo => "smo",
            EstimatorKind::Fd => "fd",
            EstimatorKind::Gyro => "gyro",
        }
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
            sw.validate(self.dt_s, self.duration_s)?;
            if self.pipeline.controller_cmd.is_some() {
                return Err(ConfigError::new(
                    "swap",
                    "cannot hot-swap away from an external controller (pipeline.controller_cmd)",
                ));
            }
        }
        Ok(())
    }
}
