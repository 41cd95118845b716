//! What a pipeline run produced ([`Outcome`]): the flight record, the
//! latency recorder, how it ended, and what the report needs besides.

use std::process::ExitStatus;
use std::time::Instant;

use quad_latency::stall::{CoreGaps, Stalls};
use quad_latency::Recorder;
use quad_record::FlightRecord;

use crate::children::Memory;
use crate::error::PipelineError;

/// The processes of a pipeline, in the order of [`quad_flight::config::Placement`].
pub const PROCESSES: [&str; 4] = ["orchestrator", "plant", "estimator", "controller"];

/// Everything a pipeline run produced.
pub struct Outcome {
    /// The run's id (in its service and node names).
    pub run_id: u64,
    /// The flight record: every completed tick's row, streamed to disk.
    pub rows: FlightRecord,
    /// The hop and compute latencies of every tick.
    pub latency: Recorder,
    /// Why the run ended early (`None`: it flew every tick).
    pub error: Option<PipelineError>,
    /// Wall time of the tick loop \[s].
    pub loop_s: f64,
    /// CLOCK_MONOTONIC \[ns] at which the run's failure was noticed: when the
    /// tick loop met it (a dead or silent stage), before anything is stopped
    /// or written (comparable with other processes' clocks: tests measure
    /// detection with it).
    pub error_noticed_ns: Option<u64>,
    /// When the tick loop started (for `loop_s` when a run ends early).
    pub(crate) loop_start: Option<Instant>,
    /// How each stage process ended.
    pub exits: Vec<(&'static str, Option<ExitStatus>)>,
    /// Restarts of the stage processes (`on_stage_failure = restart`).
    pub restarts: Vec<Restart>,
    /// Resident memory \[kB] of each process after the first
    /// [`crate::MEMORY_SAMPLE_TICK`] ticks and at the end.
    pub memory: Vec<Memory>,
    /// What the machine-stall probe saw during the run (`None`: not probed), see `quad_measure::probe`.
    pub stalls: Option<Stalls>,
    /// The scheduling and memory locking every process ran with (read back
    /// from the kernel once the chain was connected; see `pipeline.rt_priority`).
    pub rt: Vec<RtProcess>,
    /// The gaps of the orchestrator's own spin wait: stalls of the pipeline's core.
    pub core_gaps: CoreGaps,
    /// The raw hop measured before the first tick: the run's floor (`None`: not measured).
    pub floor: Option<quad_measure::floor::Floor>,
    /// The shape the run flew (placement, wait, event) and how it was settled.
    pub settled: quad_measure::shape::Settled,
}

/// What one process got of the real-time privileges asked for.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RtProcess {
    /// The process (`orchestrator`, `plant`, ...).
    pub process: &'static str,
    /// Its scheduling policy and locked memory, as the kernel reports them.
    #[serde(flatten)]
    pub state: quad_wire::rt::RtState,
}

/// One restart, for the latency report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Restart {
    /// The tick that failed (the restarted chain flies it again).
    pub tick: u64,
    /// The failure that was restarted.
    pub reason: String,
}
