//! The command line: every subcommand and its options. Two steps, as in ripgrep: clap
//! parses what the user typed into typed values (value enums, `FromStr` parsers), then
//! [`load_config`] turns them into config layers ([`Named`] values and `--set` text) and
//! loads the one validated [`FlightConfig`].

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use quad_controller::ControllerKind;
use quad_estimator::EstimatorKind;
use quad_plant::IntegratorKind;

use quad_flight::config::{
    self, parse_set, CpuBudget, FailurePolicy, FlightConfig, LoadError, Named, Overrides,
    PlacementChoice, RtClock, Scenario, SwapConfig, Wait,
};

/// `orchestrator`: fly the quadrotor in process (`sim`) or as a multi-process pipeline (`launch`).
#[derive(Debug, Parser)]
#[command(
    name = "orchestrator",
    version,
    about = "Run, measure and compare quadrotor flight controllers"
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

/// The subcommands; their doc comments are the help text.
// One value, parsed once per process: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Fly in one process with the stage libraries (deterministic reference run).
    Sim {
        #[command(flatten)]
        flight: FlightArgs,
        #[command(flatten)]
        live: Box<crate::live_view::LiveViewArgs>,
        /// Output folder for trajectory.csv and metrics.json.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Fly as a multi-process pipeline (plant, estimator, controller over iceoryx2) and measure it.
    Launch {
        #[command(flatten)]
        flight: FlightArgs,
        #[command(flatten)]
        live: Box<crate::live_view::LiveViewArgs>,
        #[command(flatten)]
        pipeline: PipelineArgs,
        /// Output folder for trajectory.csv, metrics.json and the latency report.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Real time: exit 3 when more than `pipeline.max_miss_rate` of the ticks missed their deadline.
        #[arg(long)]
        require_realtime: bool,
    },
    /// Measure the lockstep pipeline for several placements and wait strategies, next to a raw ping-pong.
    Bench {
        #[command(flatten)]
        flight: FlightArgs,
        /// Lockstep ticks per configuration.
        #[arg(long, default_value_t = 20_000)]
        ticks: u64,
        /// Time budget per configuration [s] (pathological ones stop early).
        #[arg(long, default_value_t = 5.0)]
        budget: f64,
        /// Only these configurations: `PLACEMENT/WAIT[/EVENT]`, e.g. `one-core/block/futex` (repeatable).
        #[arg(long = "only")]
        only: Vec<String>,
        /// Save the rows' figures for `placement = "auto"` on this machine (see `quad_pipeline::shape::cache`).
        #[arg(long)]
        save: bool,
        /// Bench this controller program (e.g. `".venv/bin/python python/examples/nsmc.py"`).
        #[arg(long)]
        controller_cmd: Option<String>,
        /// Folder for bench.md and bench.json.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// The far side of the bench's raw ping-pong (internal).
    #[command(hide = true)]
    Pong {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Check that nothing of a finished run is left: no process mentioning its run id, no iceoryx2
    /// service, node or file (exit 1 if something is). With --orphans: list and remove the iceoryx2
    /// node files whose owner process is dead, whatever their state (exit 0 when none is left).
    CheckClean(crate::cmd::check_clean::CheckCleanArgs),
    /// Check a run's latency against a budget file (exit 1 naming each breached line).
    CheckLatency(crate::cmd::check_latency::CheckLatencyArgs),
    Cost(crate::cmd::cost::CostArgs),
    CompareCost(crate::cmd::compare_cost::CompareCostArgs),
    /// Compare two runs' latency, with a bootstrap interval over their logs
    /// (verdict faster, slower or same per histogram).
    CompareLatency(crate::cmd::compare_latency::CompareLatencyArgs),
    /// Draw the plots of a results folder written by sim or launch.
    Plot(crate::cmd::plot::PlotArgs),
    /// Fly every controller on one scenario (or all) with the same noise and compare them.
    Compare(crate::cmd::compare::CompareArgs),
    /// Print the wire as JSON: every sample type's iceoryx2 type name, size and
    /// field offsets, the service and node names, the protocol's constants
    /// (what a stage in another language mirrors; see python/quadpipe/wire.py).
    WireSchema,
    /// Monte Carlo sweep: fly every controller over runs drawn from a spec (metrics only; shardable).
    Sweep(crate::cmd::sweep::SweepArgs),
    /// Merge the shards of a sweep into what one unsharded sweep writes.
    Merge(crate::cmd::merge::MergeArgs),
    /// Which shards of a sweep folder are done, partial or missing (exit 1 unless all are done).
    SweepStatus(crate::cmd::sweep_status::SweepStatusArgs),
    /// Serve a flight that is running to Foxglove, as an observer of its telemetry (run id: `launch` prints it).
    Live(crate::cmd::live::LiveArgs),
}

/// `--controller`, `--to`: the built-in control laws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ControllerArg {
    /// Nonlinear-surface sliding mode control with the observer (the paper's law).
    Nsmc,
    /// Conventional sliding mode control (linear surface, eq 9).
    Smc,
    /// PX4-style PID cascade (docs/decisions.md B2).
    Pid,
}

impl From<ControllerArg> for ControllerKind {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::Nsmc => ControllerKind::Nsmc,
            ControllerArg::Smc => ControllerKind::Smc,
            ControllerArg::Pid => ControllerKind::Pid,
        }
    }
}

impl From<ControllerKind> for ControllerArg {
    /// Exhaustive on purpose: a new law fails to compile here until it has a value.
    fn from(c: ControllerKind) -> Self {
        match c {
            ControllerKind::Nsmc => ControllerArg::Nsmc,
            ControllerKind::Smc => ControllerArg::Smc,
            ControllerKind::Pid => ControllerArg::Pid,
        }
    }
}

/// `--observer`: the estimators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ObserverArg {
    /// Super-twisting sliding mode observer, eq (6)-(8).
    Smo,
    /// Finite differences of the measured angles.
    Fd,
    /// Gyro rates passed through.
    Gyro,
}

impl From<ObserverArg> for EstimatorKind {
    fn from(o: ObserverArg) -> Self {
        match o {
            ObserverArg::Smo => EstimatorKind::Smo,
            ObserverArg::Fd => EstimatorKind::Fd,
            ObserverArg::Gyro => EstimatorKind::Gyro,
        }
    }
}

impl From<EstimatorKind> for ObserverArg {
    /// Exhaustive on purpose: a new estimator fails to compile here until it has a value.
    fn from(o: EstimatorKind) -> Self {
        match o {
            EstimatorKind::Smo => ObserverArg::Smo,
            EstimatorKind::Fd => ObserverArg::Fd,
            EstimatorKind::Gyro => ObserverArg::Gyro,
        }
    }
}

/// `--integrator`: how the plant advances over a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum IntegratorArg {
    /// One classical fourth-order Runge-Kutta step per tick.
    Rk4,
    /// Adaptive Dormand-Prince 5(4) over the tick (the default, the paper's ODE45).
    Dopri5,
}

impl From<IntegratorArg> for IntegratorKind {
    fn from(i: IntegratorArg) -> Self {
        match i {
            IntegratorArg::Rk4 => IntegratorKind::Rk4,
            IntegratorArg::Dopri5 => IntegratorKind::Dopri5,
        }
    }
}

impl From<IntegratorKind> for IntegratorArg {
    /// Exhaustive on purpose: a new integrator fails to compile here until it has a value.
    fn from(i: IntegratorKind) -> Self {
        match i {
            IntegratorKind::Rk4 => IntegratorArg::Rk4,
            IntegratorKind::Dopri5 => IntegratorArg::Dopri5,
        }
    }
}

/// `--on-stage-failure`: what `launch` does when a stage process dies or hangs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FailureArg {
    /// Stop the run, keep the results up to the last completed tick, exit non-zero.
    Stop,
    /// Restart the stage processes from the last completed tick's snapshots and fly on.
    Restart,
}

impl From<FailureArg> for FailurePolicy {
    fn from(f: FailureArg) -> Self {
        match f {
            FailureArg::Stop => FailurePolicy::Stop,
            FailureArg::Restart => FailurePolicy::Restart,
        }
    }
}

impl From<FailurePolicy> for FailureArg {
    /// Exhaustive on purpose: a new policy fails to compile here until it has a value.
    fn from(f: FailurePolicy) -> Self {
        match f {
            FailurePolicy::Stop => FailureArg::Stop,
            FailurePolicy::Restart => FailureArg::Restart,
        }
    }
}

/// The flight options of `sim` (and of every subcommand that flies).
#[derive(Debug, Clone, Args)]
pub struct FlightArgs {
    /// Built-in scenario supplying the defaults (docs/decisions.md SC-A..SC-C): A, B or C.
    #[arg(long)]
    pub scenario: Option<Scenario>,
    /// Control law.
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Estimator (default: smo for nsmc, fd for smc, gyro for pid).
    #[arg(long, value_enum)]
    pub observer: Option<ObserverArg>,
    /// Seed of the disturbance and noise generators.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Flight duration [s].
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Control period [s].
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Integrator of the plant.
    #[arg(long, value_enum)]
    pub integrator: Option<IntegratorArg>,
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
    #[arg(long, allow_negative_numbers = true)]
    pub swap_controller_at: Option<f64>,
    /// Hot swap: the law to switch to.
    #[arg(
        long,
        value_enum,
        requires = "swap_controller_at",
        conflicts_with = "to_cmd"
    )]
    pub to: Option<ControllerArg>,
    /// Hot swap (launch only): switch to this external controller program (with arguments).
    #[arg(long, requires = "swap_controller_at")]
    pub to_cmd: Option<String>,
    /// Do not write flight.mcap (sets `record.mcap = false`).
    #[arg(long)]
    pub no_mcap: bool,
}

impl FlightArgs {
    /// The scenario, the file and the `--set` list.
    pub fn overrides(&self) -> Result<Overrides, LoadError> {
        let sets = self
            .sets
            .iter()
            .map(|s| parse_set(s))
            .collect::<Result<_, _>>()?;
        Ok(Overrides {
            scenario: self.scenario,
            config_file: self.config.clone(),
            sets,
        })
    }

    /// The named options as typed config values.
    pub fn named(&self, n: &mut Named) -> Result<(), LoadError> {
        let controller = self.controller.map(ControllerKind::from);
        n.set_opt("controller", controller.as_ref())?;
        let observer = self.observer.map(EstimatorKind::from);
        n.set_opt("observer", observer.as_ref())?;
        n.set_opt("seed", self.seed.as_ref())?;
        n.set_opt("duration_s", self.duration.as_ref())?;
        n.set_opt("dt_s", self.dt.as_ref())?;
        let integrator = self.integrator.map(IntegratorKind::from);
        n.set_opt("plant.integrator.kind", integrator.as_ref())?;
        if self.no_noise {
            n.set("plant.noise.enabled", &false)?;
        }
        if self.no_mcap {
            n.set("record.mcap", &false)?;
        }
        if let Some(at_s) = self.swap_controller_at {
            if self.to.is_none() && self.to_cmd.is_none() {
                return Err(LoadError::Option {
                    option: "--swap-controller-at".into(),
                    msg: "needs --to KIND or --to-cmd \"PATH ARGS\"".into(),
                });
            }
            let swap = SwapConfig {
                at_s,
                to: self.to.map(ControllerKind::from),
                to_cmd: self.to_cmd.clone(),
            };
            n.set("swap", &swap)?;
        }
        Ok(())
    }
}

/// The pipeline's own options of `launch` (and `bench`).
#[derive(Debug, Clone, Args)]
pub struct PipelineArgs {
    /// Cores of orchestrator,plant,estimator,controller: auto (default: the fastest measured), a preset (one-core, orch-alone, alternate, unpinned) or e.g. `0,1,1,1`.
    #[arg(long)]
    pub placement: Option<PlacementChoice>,
    /// Wait strategy of every process: block, spin, yield, hybrid or hybrid:MICROS; or four, comma-separated.
    #[arg(long)]
    pub wait: Option<Wait>,
    /// Real-time tick rate [Hz] (default: lockstep, as fast as the chain goes).
    #[arg(long, allow_negative_numbers = true)]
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
    /// When a stage process dies or hangs (default: stop).
    #[arg(long, value_enum)]
    pub on_stage_failure: Option<FailureArg>,
    /// Real time: how the orchestrator waits for each deadline: sleep, spin (a busy core) or hybrid[:us] (sleep, then spin the last us).
    #[arg(long)]
    pub rt_clock: Option<RtClock>,
    /// SCHED_FIFO priority 1-99 for every process, with memory locking (when the machine grants them; a warning otherwise).
    #[arg(long)]
    pub rt_priority: Option<u32>,
    /// Real time with `--placement auto`: busy (the stages may poll) or idle (they block; default).
    #[arg(long)]
    pub cpu_budget: Option<CpuBudget>,
}

impl PipelineArgs {
    /// The options as typed config values (`pipeline.*`).
    pub fn named(&self, n: &mut Named) -> Result<(), LoadError> {
        n.set_opt("pipeline.placement", self.placement.as_ref())?;
        n.set_opt("pipeline.wait", self.wait.as_ref())?;
        n.set_opt("pipeline.rate_hz", self.rate.as_ref())?;
        n.set_opt("pipeline.stage_dir", self.stage_dir.as_ref())?;
        n.set_opt("pipeline.controller_cmd", self.controller_cmd.as_ref())?;
        n.set_opt("pipeline.tick_timeout_ms", self.tick_timeout_ms.as_ref())?;
        n.set_opt(
            "pipeline.on_stage_failure",
            self.on_stage_failure.map(FailurePolicy::from).as_ref(),
        )?;
        n.set_opt("pipeline.rt_clock", self.rt_clock.as_ref())?;
        n.set_opt("pipeline.rt_priority", self.rt_priority.as_ref())?;
        n.set_opt("pipeline.cpu_budget", self.cpu_budget.as_ref())
    }
}

/// Load the one validated config of a subcommand: scenario defaults, the
/// `--config` file, the named options (flight and, for `launch`, pipeline),
/// then `--set`, which wins.
pub fn load_config(
    flight: &FlightArgs,
    pipeline: Option<&PipelineArgs>,
) -> Result<FlightConfig, LoadError> {
    let o = flight.overrides()?;
    let mut named = Named::default();
    if let Some(p) = pipeline {
        p.named(&mut named)?;
    }
    flight.named(&mut named)?;
    config::load_with(&o, &named)
}

/// The config field each named option sets (see [`FlightArgs::named`] and
/// [`PipelineArgs::named`]), so that a refusal by clap names the field too.
pub const OPTION_FIELDS: [(&str, &str); 20] = [
    ("--scenario", "scenario"),
    ("--controller", "controller"),
    ("--observer", "observer"),
    ("--seed", "seed"),
    ("--duration", "duration_s"),
    ("--dt", "dt_s"),
    ("--integrator", "plant.integrator.kind"),
    ("--swap-controller-at", "swap.at_s"),
    ("--to", "swap.to"),
    ("--to-cmd", "swap.to_cmd"),
    ("--placement", "pipeline.placement"),
    ("--wait", "pipeline.wait"),
    ("--rate", "pipeline.rate_hz"),
    ("--stage-dir", "pipeline.stage_dir"),
    ("--controller-cmd", "pipeline.controller_cmd"),
    ("--tick-timeout-ms", "pipeline.tick_timeout_ms"),
    ("--on-stage-failure", "pipeline.on_stage_failure"),
    ("--rt-clock", "pipeline.rt_clock"),
    ("--rt-priority", "pipeline.rt_priority"),
    ("--cpu-budget", "pipeline.cpu_budget"),
];

/// A clap error as the one line the user sees (without the usage block and
/// the "For more information" hint), for exit code 2. A refused value of a
/// named option also names the config field it sets.
pub fn one_line_error(e: &clap::Error) -> String {
    use clap::error::{ContextKind, ContextValue};
    let text = e.render().to_string();
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:"))
        .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
        .collect();
    let mut line = parts.join(" ");
    if let Some(ContextValue::String(arg)) = e.get(ContextKind::InvalidArg) {
        let option = arg.split_whitespace().next().unwrap_or_default();
        if let Some((_, field)) = OPTION_FIELDS.iter().find(|(o, _)| *o == option) {
            line.push_str(&format!(" (config field `{field}`)"));
        }
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("orchestrator").chain(args.iter().copied()))
    }

    fn flight(args: &[&str]) -> FlightArgs {
        let mut a = vec!["sim"];
        a.extend_from_slice(args);
        match parse(&a).expect("parses").cmd {
            Cmd::Sim { flight, .. } => flight,
            other => panic!("not sim: {other:?}"),
        }
    }

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn every_named_option_has_its_config_field() {
        let cmd = Cli::command();
        let not_config = [
            "--config",
            "--set",
            "--out",
            "--no-noise",
            "--no-mcap",
            "--require-realtime",
        ];
        for sub in ["sim", "launch"] {
            let sc = cmd.find_subcommand(sub).expect("subcommand");
            for a in sc.get_arguments() {
                let Some(long) = a.get_long() else { continue };
                let option = format!("--{long}");
                if not_config.contains(&option.as_str())
                    || long == "help"
                    || long.starts_with("live")
                {
                    continue;
                }
                assert!(
                    OPTION_FIELDS.iter().any(|(o, _)| *o == option),
                    "{sub} {option} is missing from OPTION_FIELDS"
                );
            }
        }
    }

    #[test]
    fn value_enums_name_every_kind_as_its_config_spelling() {
        for c in ControllerArg::value_variants() {
            let kind = ControllerKind::from(*c);
            assert_eq!(ControllerArg::from(kind), *c);
            let name = c.to_possible_value().expect("visible");
            assert_eq!(
                toml::Value::try_from(kind).expect("serialises"),
                toml::Value::String(name.get_name().into())
            );
        }
        for o in ObserverArg::value_variants() {
            let kind = EstimatorKind::from(*o);
            assert_eq!(ObserverArg::from(kind), *o);
            let name = o.to_possible_value().expect("visible");
            assert_eq!(
                toml::Value::try_from(kind).expect("serialises"),
                toml::Value::String(name.get_name().into())
            );
        }
        for i in IntegratorArg::value_variants() {
            let kind = IntegratorKind::from(*i);
            assert_eq!(IntegratorArg::from(kind), *i);
            let name = i.to_possible_value().expect("visible");
            assert_eq!(
                toml::Value::try_from(kind).expect("serialises"),
                toml::Value::String(name.get_name().into())
            );
        }
        for f in FailureArg::value_variants() {
            let kind = FailurePolicy::from(*f);
            assert_eq!(FailureArg::from(kind), *f);
            let name = f.to_possible_value().expect("visible");
            assert_eq!(
                toml::Value::try_from(kind).expect("serialises"),
                toml::Value::String(name.get_name().into())
            );
        }
    }

    #[test]
    fn named_options_are_applied_as_typed_values_and_set_wins() {
        let a = flight(&[
            "--scenario",
            "c",
            "--controller",
            "pid",
            "--duration",
            "2.5",
            "--dt",
            "0.002",
            "--integrator",
            "rk4",
            "--no-noise",
            "--seed",
            "9",
            "--set",
            "seed=10",
            "--swap-controller-at",
            "1",
            "--to",
            "smc",
        ]);
        let c = load_config(&a, None).expect("loads");
        assert_eq!(c.scenario, Scenario::C);
        assert_eq!(c.controller, ControllerKind::Pid);
        assert_eq!(c.observer_kind(), EstimatorKind::Gyro);
        assert_eq!((c.duration_s, c.dt_s), (2.5, 0.002));
        assert_eq!(c.plant.integrator.kind, IntegratorKind::Rk4);
        assert!(!c.plant.noise.enabled);
        assert_eq!(c.seed, 10, "--set wins over --seed");
        let sw = c.swap.expect("swap");
        assert_eq!((sw.at_s, sw.to), (1.0, Some(ControllerKind::Smc)));
    }

    #[test]
    fn pipeline_options_are_typed() {
        let cli = parse(&[
            "launch",
            "--placement",
            "0,1,-,1",
            "--wait",
            "spin,block,block,block",
            "--rate",
            "500",
            "--on-stage-failure",
            "restart",
            "--tick-timeout-ms",
            "700",
            "--rt-clock",
            "hybrid:50",
            "--rt-priority",
            "40",
            "--set",
            "pipeline.max_restarts=5",
        ])
        .expect("parses");
        let Cmd::Launch {
            flight, pipeline, ..
        } = cli.cmd
        else {
            panic!("launch");
        };
        let c = load_config(&flight, Some(&pipeline)).expect("loads");
        assert_eq!(
            c.pipeline.placement.cores(),
            [Some(0), Some(1), None, Some(1)]
        );
        assert_eq!(c.pipeline.wait.to_string(), "spin,block,block,block");
        assert_eq!(c.pipeline.rate_hz, Some(500.0));
        assert_eq!(c.pipeline.on_stage_failure, FailurePolicy::Restart);
        assert_eq!(c.pipeline.tick_timeout_ms, 700);
        assert_eq!(c.pipeline.max_restarts, 5);
        assert_eq!(c.pipeline.rt_clock, RtClock::Hybrid { spin_us: 50 });
        assert_eq!(c.pipeline.rt_priority, Some(40));
        assert!(c.pipeline.mlock(), "memory locking comes with rt_priority");
    }

    #[test]
    fn rt_options_are_refused_naming_their_field() {
        for (args, field) in [
            (&["launch", "--rt-clock", "nap"][..], "pipeline.rt_clock"),
            (
                &["launch", "--rt-priority", "x"][..],
                "pipeline.rt_priority",
            ),
        ] {
            let line = one_line_error(&parse(args).expect_err("refused"));
            assert!(line.contains(field), "{args:?}: `{line}`");
        }
        for (set, field, hint) in [
            ("pipeline.rt_priority=0", "pipeline.rt_priority", "1..=99"),
            (
                "pipeline.rt_spin_us=1000",
                "pipeline.rt_spin_us",
                "rt_clock = \"hybrid:1000\"",
            ),
            (
                "pipeline.rt_clock=\"hybrid:x\"",
                "pipeline.rt_clock",
                "microseconds",
            ),
        ] {
            let a = flight(&["--set", set]);
            let e = load_config(&a, None).expect_err("refused").to_string();
            assert!(e.contains(field) && e.contains(hint), "{set}: `{e}`");
        }
        for (text, clock) in [
            ("sleep", RtClock::Sleep),
            ("spin", RtClock::Spin),
            ("hybrid", RtClock::Hybrid { spin_us: 200 }),
            ("hybrid:7", RtClock::Hybrid { spin_us: 7 }),
        ] {
            assert_eq!(text.parse::<RtClock>(), Ok(clock));
        }
        assert_eq!(RtClock::Spin.spin_ns(100_000), 100_000);
        assert_eq!(RtClock::Sleep.spin_ns(100_000), 0);
    }

    #[test]
    fn bad_input_is_one_line_naming_the_option() {
        for (args, name) in [
            (&["sim", "--controller", "lqr"][..], "--controller"),
            (&["sim", "--observer", "kalman"][..], "--observer"),
            (&["sim", "--scenario", "D"][..], "--scenario"),
            (&["launch", "--placement", "1,2"][..], "--placement"),
            (&["launch", "--wait", "nap"][..], "--wait"),
            (
                &["launch", "--on-stage-failure", "retry"][..],
                "--on-stage-failure",
            ),
        ] {
            let e = parse(args).expect_err("refused");
            let line = one_line_error(&e);
            assert!(line.contains(name), "{args:?}: `{line}` names {name}");
            assert!(!line.contains('\n'), "{args:?}: one line: `{line}`");
            let field = OPTION_FIELDS
                .iter()
                .find(|(o, _)| *o == name)
                .map(|(_, f)| *f)
                .expect("known option");
            assert!(line.contains(field), "{args:?}: `{line}` names {field}");
        }
        let a = flight(&["--swap-controller-at", "1"]);
        let e = load_config(&a, None).expect_err("needs a target");
        assert!(e.to_string().contains("--to"), "{e}");
        let a = flight(&["--dt", "-0.001"]);
        let e = load_config(&a, None).expect_err("negative dt");
        assert!(e.to_string().contains("dt_s"), "{e}");
    }
}
