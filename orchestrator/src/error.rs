//! What a subcommand can end with. Every library keeps its own error enum
//! (config [`quad_flight::config::LoadError`], pipeline set-up
//! [`quad_pipeline::SetupError`], run [`quad_pipeline::PipelineError`],
//! flight [`quad_flight::FlightError`], plots [`quad_plot::PlotError`],
//! sweeps [`quad_sweep::SweepError`], bench [`quad_measure::bench::BenchError`]);
//! this one only sorts them into the two outcomes a caller can act on, and
//! the binary's `main` is the one place that turns them into exit codes.

use std::path::PathBuf;

/// Exit code for refused input: config, options, output folder.
pub const EXIT_USAGE: u8 = 2;
/// Exit code for a run that failed at run time (divergence, stage failure,
/// I/O), or a latency budget breached (`check-latency`).
pub const EXIT_FAILED: u8 = 1;
/// Exit code for a real-time run that flew every tick but did not hold real
/// time (`launch --require-realtime`: more than `pipeline.max_miss_rate` missed).
pub const EXIT_REALTIME: u8 = 3;

/// Why a subcommand did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    // --- refused before anything ran (exit 2) ---
    #[error(transparent)]
    Config(#[from] quad_flight::config::LoadError),
    #[error(transparent)]
    Setup(#[from] quad_pipeline::SetupError),
    /// A sweep spec refused, naming its field.
    #[error(transparent)]
    Spec(#[from] quad_sweep::spec::SpecError),
    /// Command-line usage (clap's message, or an option refused by its meaning).
    #[error("{0}")]
    Usage(String),
    /// The live view refused its options or could not start.
    #[error(transparent)]
    Live(#[from] quad_record::live::LiveError),
    #[error("--out {}: {what}: {source}", path.display())]
    Output {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    // --- failed while running (exit 1) ---
    #[error(transparent)]
    Flight(#[from] quad_flight::FlightError),
    #[error(transparent)]
    Pipeline(#[from] quad_pipeline::PipelineError),
    #[error("writing results to {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] quad_plot::PlotError),
    /// The overlay figures of one scenario of `compare`.
    #[error("plots of scenario {scenario}: {source}")]
    ScenarioPlots {
        scenario: &'static str,
        #[source]
        source: quad_plot::PlotError,
    },
    /// A sweep or merge: refused input or a failure, as [`quad_sweep::SweepError::is_usage`] says.
    #[error(transparent)]
    Sweep(#[from] quad_sweep::SweepError),
    #[error(transparent)]
    Bench(#[from] quad_measure::bench::BenchError),
    /// The hidden `pong` side of bench's raw ping-pong.
    #[error("pong: {0}")]
    Pong(#[source] quad_measure::bench::BenchError),
    /// A latency budget file refused (`check-latency --budget`).
    #[error(transparent)]
    Budget(#[from] quad_latency::budget::BudgetError),
    /// A run's interval log that cannot be read (`compare-latency`).
    #[error(transparent)]
    Hlog(#[from] quad_latency::hlog::HlogError),
    // --- flew, but did not hold real time (exit 3) ---
    /// `launch --require-realtime`: the `real time not held: ...` line.
    #[error("{0}")]
    RealtimeNotHeld(String),
    /// A command stopped by SIGINT or SIGTERM after writing what was done
    /// (exit 128 + `signal`: 130, 143; see [`crate::signals`]).
    #[error("{msg}")]
    Interrupted { signal: i32, msg: String },
    /// `live RUN_ID`: the run's telemetry could not be opened (no such run
    /// flying, or it ended).
    #[error("run {run}: cannot watch it: {source}")]
    Observe {
        run: String,
        #[source]
        source: quad_wire::transport::TransportError,
    },
    /// A run that failed for a reason its own layer already described
    /// (e.g. `check-clean` finding leftovers).
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// The process exit code: [`EXIT_USAGE`] for refused input,
    /// [`EXIT_FAILED`] for a failed run or a breached budget,
    /// [`EXIT_REALTIME`] for real time not held, `128 + signal` for a
    /// command stopped by a signal.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Config(_)
            | CliError::Setup(_)
            | CliError::Spec(_)
            | CliError::Usage(_)
            | CliError::Output { .. }
            | CliError::Live(_)
            | CliError::Budget(_)
            | CliError::Hlog(_) => EXIT_USAGE,
            CliError::RealtimeNotHeld(_) => EXIT_REALTIME,
            CliError::Interrupted { signal, .. } => crate::signals::exit_code(*signal),
            CliError::Sweep(e) if e.is_usage() => EXIT_USAGE,
            CliError::Flight(_)
            | CliError::Pipeline(_)
            | CliError::Write { .. }
            | CliError::Plot(_)
            | CliError::ScenarioPlots { .. }
            | CliError::Sweep(_)
            | CliError::Bench(_)
            | CliError::Pong(_)
            | CliError::Observe { .. }
            | CliError::Failed(_) => EXIT_FAILED,
        }
    }

    /// Wrap an I/O error of writing `path`.
    pub fn write(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> CliError {
        let path = path.into();
        move |source| CliError::Write { path, source }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refused_input_exits_2_and_failed_runs_exit_1() {
        assert_eq!(CliError::Usage("x".into()).exit_code(), 2);
        let io = || std::io::Error::other("disk full");
        assert_eq!(
            CliError::Output {
                path: "o".into(),
                what: "cannot create folder",
                source: io()
            }
            .exit_code(),
            2
        );
        assert_eq!(CliError::write("o/x")(io()).exit_code(), 1);
        assert_eq!(
            CliError::Pipeline(quad_pipeline::PipelineError::Interrupted { tick: 1 }).exit_code(),
            1
        );
        let silent = || quad_measure::bench::BenchError::PingSilent { secs: 5 };
        assert_eq!(CliError::from(silent()).exit_code(), 1);
        let pong = CliError::Pong(silent());
        assert_eq!(pong.exit_code(), 1);
        assert_eq!(pong.to_string(), "pong: ping went silent for 5 s");
        assert_eq!(
            CliError::RealtimeNotHeld("real time not held".into()).exit_code(),
            3
        );
    }
}
