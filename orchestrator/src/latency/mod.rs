//! Per-stage latency and jitter of a pipeline run, recorded in
//! HdrHistograms, and the latency report: `latency.json`, `latency.md` and
//! `latency.hlog` (an HdrHistogram interval log, one tagged interval per
//! second of run time per histogram, readable by the standard HdrHistogram
//! tools, e.g. `HistogramLogProcessor -csv -tag hop.plant_to_estimator`).
//!
//! Hops are measured from the CLOCK_MONOTONIC stamps in the sample headers:
//! `hop = receiver's recv_ns - sender's publish_ns`; compute times are what
//! each stage reports in `compute_ns`.
//!
//! * [`recorder`]: the histograms and the per-second interval log, allocation-free per tick;
//! * [`sequence`]: lost / duplicate / out-of-order samples from tick numbers;
//! * [`hlog`]: writing the interval log;
//! * [`report`]: `latency.json` and `latency.md`;
//! * [`breakdown`]: where a tick's time goes (hops, computes, overheads, the orchestrator's share).

pub mod breakdown;
pub mod hlog;
pub mod recorder;
pub mod report;
pub mod sequence;

pub use breakdown::Breakdown;
pub use recorder::{Recorder, Summary, TickLatencies};
pub use report::{cpu_description, markdown_table, us};
pub use sequence::{Seen, SequenceCheck};

/// What is measured, in chain order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    HopOrchestratorToPlant,
    ComputePlant,
    /// A stage's own work besides computing: `publish_ns - recv_ns - compute_ns`
    /// (taking the input, loaning and stamping the output; issue 9 item 6).
    OverheadPlant,
    HopPlantToEstimator,
    ComputeEstimator,
    OverheadEstimator,
    HopEstimatorToController,
    ComputeController,
    OverheadController,
    HopControllerToOrchestrator,
    /// Lockstep only: the orchestrator's own work between taking command
    /// `k` and publishing tick `k + 1` (checks, the row, the next tick).
    OrchestratorBetweenTicks,
    /// Tick sent to command received, at the orchestrator.
    EndToEnd,
    /// Real time only: tick sent minus its deadline.
    StartJitter,
}

impl Metric {
    pub const ALL: [Metric; 13] = [
        Metric::HopOrchestratorToPlant,
        Metric::ComputePlant,
        Metric::OverheadPlant,
        Metric::HopPlantToEstimator,
        Metric::ComputeEstimator,
        Metric::OverheadEstimator,
        Metric::HopEstimatorToController,
        Metric::ComputeController,
        Metric::OverheadController,
        Metric::HopControllerToOrchestrator,
        Metric::OrchestratorBetweenTicks,
        Metric::EndToEnd,
        Metric::StartJitter,
    ];

    /// Name in the report and tag in the interval log.
    pub fn name(self) -> &'static str {
        match self {
            Metric::HopOrchestratorToPlant => "hop.orchestrator_to_plant",
            Metric::ComputePlant => "compute.plant",
            Metric::OverheadPlant => "overhead.plant",
            Metric::OverheadEstimator => "overhead.estimator",
            Metric::OverheadController => "overhead.controller",
            Metric::OrchestratorBetweenTicks => "orchestrator.between_ticks",
            Metric::HopPlantToEstimator => "hop.plant_to_estimator",
            Metric::ComputeEstimator => "compute.estimator",
            Metric::HopEstimatorToController => "hop.estimator_to_controller",
            Metric::ComputeController => "compute.controller",
            Metric::HopControllerToOrchestrator => "hop.controller_to_orchestrator",
            Metric::EndToEnd => "tick.end_to_end",
            Metric::StartJitter => "tick.start_jitter",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}
