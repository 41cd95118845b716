//! Why a pipeline refused to start, or ended early. Decisions (restart or
//! stop, the exit code) match these variants; nothing parses their text.

use std::path::PathBuf;

use quad_wire::transport::TransportError;

/// Refused before any process starts (bad options, missing binaries): the
/// binary maps these to exit code 2, like bad config.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The stage binaries are looked for beside the orchestrator's own.
    #[error("cannot locate the orchestrator executable: {0}")]
    OwnExe(#[source] std::io::Error),
    /// The orchestrator's path has no parent folder.
    #[error("the orchestrator executable has no folder")]
    NoExeFolder,
    /// A stage binary is missing.
    #[error("stage binary `{}` not found or not executable (build it with `cargo build --release --workspace`, or set --stage-dir)", path.display())]
    StageBinary {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// An outside program's command line is empty.
    #[error("{option} is empty")]
    EmptyCommand {
        /// The option that gave it (e.g. `--controller-cmd`).
        option: &'static str,
    },
    /// An outside program is missing.
    #[error("{option}: `{}` not found or not executable", path.display())]
    External {
        /// The option that named it.
        option: &'static str,
        /// The program looked for.
        path: PathBuf,
    },
    /// The placement names a core this machine does not have.
    #[error("invalid config: `pipeline.placement` uses core {core}, but this machine has {cores} cores (0..{})", cores.saturating_sub(1))]
    NoSuchCore {
        /// The core named.
        core: usize,
        /// Online cores of this machine.
        cores: usize,
    },
}

/// The pipeline could not be set up (ports, processes, connection).
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The orchestrator's own ports.
    #[error("{0}")]
    Ports(#[source] TransportError),
    /// A stage's job could not be encoded.
    #[error("cannot encode a job: {0}")]
    Encode(#[source] serde_json::Error),
    /// A stage process could not be started.
    #[error("cannot start {stage} ({}): {source}", prog.display())]
    Spawn {
        /// The stage.
        stage: &'static str,
        /// Its program.
        prog: PathBuf,
        /// Why it did not start.
        #[source]
        source: std::io::Error,
    },
    /// A stage process has no stdin to take its job.
    #[error("{stage}: no stdin")]
    NoStdin {
        /// The stage.
        stage: &'static str,
    },
    /// A stage's job could not be written to its stdin.
    #[error("cannot hand {stage} its job: {source}")]
    Job {
        /// The stage.
        stage: &'static str,
        /// Why it could not be written.
        #[source]
        source: std::io::Error,
    },
    /// A stage process ended before the chain was connected.
    #[error("{stage} {status} during start-up")]
    ExitedAtStart {
        /// The stage.
        stage: &'static str,
        /// How it ended (exit code or signal).
        status: String,
    },
    /// A stage of another protocol version refused the orchestrator's `--protocol` at once.
    #[error("{stage} speaks protocol v{theirs}, this orchestrator v{ours}")]
    Protocol {
        /// The stage.
        stage: &'static str,
        /// Its protocol version.
        theirs: u32,
        /// The orchestrator's.
        ours: u32,
    },
    /// A stage did not attach its ports in time.
    #[error("{stage} did not connect within {ms} ms")]
    NotConnected {
        /// The stage.
        stage: &'static str,
        /// How long it was waited for \[ms].
        ms: u128,
    },
    /// The orchestrator could not pin itself to its core.
    #[error(transparent)]
    Pin(#[from] quad_wire::host::PinError),
}

/// Why a pipeline run ended early. The messages name the stage and the tick.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The pipeline did not get to its first tick.
    #[error("pipeline did not start: {0}")]
    Start(#[from] StartError),
    /// A stage process exited or was killed (a restart can cure this).
    #[error("stage {stage} failed at tick {tick}: the process {status}")]
    Died {
        /// The stage.
        stage: &'static str,
        /// The tick it failed at.
        tick: u64,
        /// How it ended (exit code or signal).
        status: String,
    },
    /// Every stage is alive but one's output for `tick` did not come (a restart can cure this).
    #[error("stage {stage} failed at tick {tick}: no output for tick {tick} within {waited_ms} ms (hung?)")]
    Hung {
        /// The stage.
        stage: &'static str,
        /// The tick it failed at.
        tick: u64,
        /// How long its output was waited for \[ms].
        waited_ms: u128,
    },
    /// The plant's state left the bounds (deterministic: a restart would repeat it).
    #[error("stage {stage} failed at tick {tick}: {}", diverged_text(*ended))]
    Diverged {
        /// The stage (the plant).
        stage: &'static str,
        /// The tick it failed at.
        tick: u64,
        /// Simulated time \[s] and tick of the measurement that carried the error.
        ended: Option<(f64, u64)>,
    },
    /// A sample failed the checks (run id, protocol, non-finite values), at
    /// the orchestrator (`refused_by_stage` false) or at a stage.
    #[error("stage {stage} failed at tick {tick}: {}", malformed_text(*refused_by_stage, what))]
    Malformed {
        /// The stage whose sample (or refusal) it was.
        stage: &'static str,
        /// The tick it failed at.
        tick: u64,
        /// Refused by the stage itself rather than by the orchestrator.
        refused_by_stage: bool,
        /// What was wrong with it.
        what: String,
    },
    /// A stage reported another failure on its output (a controller's
    /// exception or its law's fault); its own message says what.
    #[error("stage {stage} failed at tick {tick}: the {stage} reported its own error (its message above says what)")]
    StageFailed {
        /// The stage.
        stage: &'static str,
        /// The tick it failed at.
        tick: u64,
    },
    /// The orchestrator's own consistency checks.
    #[error("stage orchestrator failed at tick {tick}: command arrived without its measurement or estimate")]
    Incomplete {
        /// The tick.
        tick: u64,
    },
    /// A STOP came down the chain that the orchestrator did not send.
    #[error("stage pipeline failed at tick {tick}: unexpected STOP")]
    UnexpectedStop {
        /// The tick.
        tick: u64,
    },
    /// The orderly STOP did not come back round the chain.
    #[error("stage pipeline failed at tick {tick}: STOP did not come back within 2 s")]
    StopTimeout {
        /// The tick.
        tick: u64,
    },
    /// The restart policy's limit was reached.
    #[error("stage pipeline failed at tick {tick}: gave up after {restarts} restarts; last failure: {last}")]
    GaveUp {
        /// The tick.
        tick: u64,
        /// Restarts done.
        restarts: usize,
        /// The failure that was not restarted.
        last: Box<PipelineError>,
    },
    /// SIGINT or SIGTERM: stopped on request.
    #[error("interrupted by signal at tick {tick}")]
    Interrupted {
        /// The tick.
        tick: u64,
    },
    /// Stopped by the caller (e.g. a bench's time budget).
    #[error("stopped by the caller at tick {tick}")]
    Aborted {
        /// The tick.
        tick: u64,
    },
    /// The orchestrator's own transport failed.
    #[error("orchestrator transport: {0}")]
    Transport(#[from] TransportError),
}

fn diverged_text(ended: Option<(f64, u64)>) -> String {
    match ended {
        Some((t, k)) => format!(
            "the plant diverged in the tick ending at t = {t:.4} s (tick {k}); see its message above"
        ),
        None => "the plant diverged".into(),
    }
}

fn malformed_text(refused_by_stage: bool, what: &str) -> String {
    if refused_by_stage {
        "refused a malformed sample; see its message above".into()
    } else {
        format!("malformed sample: {what}")
    }
}

impl PipelineError {
    /// A failure a restart can cure: the process died or hung (not a
    /// deterministic error such as a diverging plant, which would recur).
    pub fn restartable(&self) -> bool {
        matches!(
            self,
            PipelineError::Died { .. } | PipelineError::Hung { .. }
        )
    }

    /// The stage the failure is attributed to, if any.
    pub fn stage(&self) -> Option<&'static str> {
        match self {
            PipelineError::Died { stage, .. }
            | PipelineError::Hung { stage, .. }
            | PipelineError::Diverged { stage, .. }
            | PipelineError::Malformed { stage, .. }
            | PipelineError::StageFailed { stage, .. } => Some(stage),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_dead_or_hung_stages_are_restartable() {
        let died = PipelineError::Died {
            stage: "plant",
            tick: 3,
            status: "was killed (SIGKILL)".into(),
        };
        let hung = PipelineError::Hung {
            stage: "estimator",
            tick: 3,
            waited_ms: 500,
        };
        let diverged = PipelineError::Diverged {
            stage: "plant",
            tick: 3,
            ended: None,
        };
        assert!(died.restartable() && hung.restartable());
        assert!(!diverged.restartable());
        assert!(!PipelineError::Interrupted { tick: 3 }.restartable());
        assert_eq!(
            died.to_string(),
            "stage plant failed at tick 3: the process was killed (SIGKILL)"
        );
        assert_eq!(
            hung.to_string(),
            "stage estimator failed at tick 3: no output for tick 3 within 500 ms (hung?)"
        );
    }
}
