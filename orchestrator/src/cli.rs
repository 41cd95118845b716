//! Command-line options shared by the subcommands, turned into config
//! [`Overrides`](crate::config::Overrides).

use std::path::PathBuf;

use clap::Args;

use crate::config::{parse_set, LoadError, Overrides, Scenario};

/// The flight options of `sim` (and of every subcommand that flies).
#[derive(Debug, Clone, Args)]
pub struct FlightArgs {
    /// Built-in scenario supplying the defaults (DECISIONS.md section 5).
    #[arg(long, value_parser = parse_scenario)]
    pub scenario: Option<Scenario>,
    /// Control law: nsmc, smc or pid.
    #[arg(long)]
    pub controller: Option<String>,
    /// Estimator: smo, fd or gyro (default: smo for nsmc, fd for smc, gyro for pid).
    #[arg(long)]
    pub observer: Option<String>,
    /// Seed of the disturbance and noise generators.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Flight duration [s].
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Control period [s].
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Integrator: rk4 or dopri5.
    #[arg(long)]
    pub integrator: Option<String>,
    /// Turn off the disturbance and the measurement noise.
    #[arg(long)]
    pub no_noise: bool,
    /// TOML file with config values (merged over the scenario defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override any config value: `--set plant.params.mass_kg=0.25` (repeatable, applied last).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Hot swap: switch the control law at this time [s] (with --to or --to-cmd).
    #[arg(long)]
    pub swap_controller_at: Option<f64>,
    /// Hot swap: the law to switch to: nsmc, smc or pid.
    #[arg(long, requires = "swap_controller_at", conflicts_with = "to_cmd")]
    pub to: Option<String>,
    /// Hot swap (launch only): switch to this external controller program (with arguments).
    #[arg(long, requires = "swap_controller_at")]
    pub to_cmd: Option<String>,
}

fn parse_scenario(s: &str) -> Result<Scenario, String> {
    s.parse()
}

impl FlightArgs {
    pub fn overrides(&self) -> Result<Overrides, LoadError> {
        let mut sets = Vec::new();
        let q = |s: &str| format!("\"{s}\"");
        if let Some(c) = &self.controller {
            sets.push(("controller".to_string(), q(c)));
        }
        if let Some(o) = &self.observer {
            sets.push(("observer".to_string(), q(o)));
        }
        if let Some(s) = self.seed {
            sets.push(("seed".to_string(), s.to_string()));
        }
        if let Some(d) = self.duration {
            sets.push(("duration_s".to_string(), fmt_f64(d)));
        }
        if let Some(d) = self.dt {
            sets.push(("dt_s".to_string(), fmt_f64(d)));
        }
        if let Some(i) = &self.integrator {
            sets.push(("plant.integrator.kind".to_string(), q(i)));
        }
        if self.no_noise {
            sets.push(("plant.noise.enabled".to_string(), "false".to_string()));
        }
        if let Some(at) = self.swap_controller_at {
            let target = match (&self.to, &self.to_cmd) {
                (Some(to), _) => format!("to = {}", q(to)),
                (None, Some(c)) => format!("to_cmd = {c:?}"),
                (None, None) => {
                    return Err(LoadError::Set {
                        arg: "--swap-controller-at".into(),
                        msg: "needs --to KIND or --to-cmd \"PATH ARGS\"".into(),
                    })
                }
            };
            sets.push((
                "swap".to_string(),
                format!("{{ at_s = {}, {target} }}", fmt_f64(at)),
            ));
        }
        for s in &self.sets {
            sets.push(parse_set(s)?);
        }
        Ok(Overrides {
            scenario: self.scenario,
            config_file: self.config.clone(),
            sets,
        })
    }
}

/// A float as a TOML literal (TOML has `nan` and `inf`, and needs a `.` or exponent).
pub fn fmt_f64(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    } else {
        format!("{v:?}")
    }
}

/// The pipeline's own options of `launch` (and `bench`).
#[derive(Debug, Clone, Args)]
pub struct PipelineArgs {
    /// Cores of orchestrator,plant,estimator,controller: a preset (one-core, orch-alone, alternate, unpinned) or e.g. `0,1,1,1`.
    #[arg(long)]
    pub placement: Option<String>,
    /// Wait strategy of every process: block, spin, hybrid or hybrid:<us>.
    #[arg(long)]
    pub wait: Option<String>,
    /// Real-time tick rate [Hz] (default: lockstep, as fast as the chain goes).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Folder with the stage binaries (default: next to this executable).
    #[arg(long)]
    pub stage_dir: Option<PathBuf>,
    /// Run this program (with arguments) as the controller process; it must speak the stage protocol.
    #[arg(long)]
    pub controller_cmd: Option<String>,
    /// Deadline for one tick's chain before the run is declared failed [ms].
    #[arg(long)]
    pub tick_timeout_ms: Option<u64>,
    /// When a stage process dies or hangs: stop (default) or restart it and fly on.
    #[arg(long)]
    pub on_stage_failure: Option<String>,
}

impl PipelineArgs {
    /// The options as config overrides (`pipeline.*`).
    pub fn sets(&self) -> Vec<(String, String)> {
        let q = |s: &str| format!("{s:?}");
        let mut v = Vec::new();
        if let Some(p) = &self.placement {
            v.push(("pipeline.placement".to_string(), q(p)));
        }
        if let Some(w) = &self.wait {
            v.push(("pipeline.wait".to_string(), q(w)));
        }
        if let Some(r) = self.rate {
            v.push(("pipeline.rate_hz".to_string(), fmt_f64(r)));
        }
        if let Some(d) = &self.stage_dir {
            v.push(("pipeline.stage_dir".to_string(), q(&d.to_string_lossy())));
        }
        if let Some(c) = &self.controller_cmd {
            v.push(("pipeline.controller_cmd".to_string(), q(c)));
        }
        if let Some(t) = self.tick_timeout_ms {
            v.push(("pipeline.tick_timeout_ms".to_string(), t.to_string()));
        }
        if let Some(f) = &self.on_stage_failure {
            v.push(("pipeline.on_stage_failure".to_string(), q(f)));
        }
        v
    }
}
