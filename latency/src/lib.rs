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
//! * [`hlog`]: writing and reading the interval log;
//! * [`stall`]: what the machine-stall probe saw, and the late ticks;
//! * [`cause`]: one cause per late tick (stage overrun, machine, pipeline core, unexplained);
//! * [`compare`]: two runs compared, with a bootstrap interval over their logs' intervals;
//! * [`budget`]: latency budgets (absolute or relative to the run's floor), JUnit and markdown results;
//! * [`realtime`]: whether a real-time run held real time, in one line;
//! * [`breakdown`]: where a tick's time goes (hops, computes, overheads, the orchestrator's share);
//! * [`swap`]: a hot swap's tick, controllers and missed ticks, in one line.

#![warn(missing_docs)]

pub mod breakdown;
pub mod budget;
pub mod cause;
pub mod compare;
pub mod cost;
pub mod hlog;
pub mod realtime;
pub mod recorder;
pub mod sequence;
pub mod shape;
pub mod stall;
pub mod swap;

pub use breakdown::Breakdown;
pub use recorder::{Recorder, Summary, TickLatencies};
pub use sequence::{Seen, SequenceCheck};
pub use swap::HotSwap;

/// What is measured, in chain order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Orchestrator to plant: the tick sample in flight.
    HopOrchestratorToPlant,
    /// The plant's step (measure, then advance).
    ComputePlant,
    /// A stage's own work besides computing: `publish_ns - recv_ns - compute_ns`
    /// (taking the input, loaning and stamping the output).
    OverheadPlant,
    /// Plant to estimator: the measurement in flight.
    HopPlantToEstimator,
    /// The estimator's step.
    ComputeEstimator,
    /// The estimator's own work besides computing (as [`Metric::OverheadPlant`]).
    OverheadEstimator,
    /// Estimator to controller: the estimate in flight.
    HopEstimatorToController,
    /// The controller's step.
    ComputeController,
    /// The controller's own work besides computing (as [`Metric::OverheadPlant`]).
    OverheadController,
    /// Controller to orchestrator: the command in flight.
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
    /// The parts of a tick's chain, in chain order (the head of
    /// [`Metric::ALL`]): per tick their values add up to its end-to-end time.
    pub const CHAIN: [Metric; 10] = match Metric::ALL.first_chunk::<10>() {
        Some(c) => *c,
        None => panic!("ALL starts with the chain"),
    };

    /// The four hops of the chain, in chain order.
    pub const HOPS: [Metric; 4] = [
        Metric::HopOrchestratorToPlant,
        Metric::HopPlantToEstimator,
        Metric::HopEstimatorToController,
        Metric::HopControllerToOrchestrator,
    ];

    /// Every metric, the chain first ([`Metric::CHAIN`]), then the rest.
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

/// The machine's CPU model, from `/proc/cpuinfo` (`unknown CPU` without one).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// The machine's CPU, from `/proc/cpuinfo`, and its core count.
pub fn cpu_description() -> String {
    let model = cpu_model();
    // Online CPUs of the machine (not the affinity mask of this pinned process).
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    format!("{model}, {n} cores")
}

/// Format ns as microseconds with 2 decimals.
pub fn us(ns: f64) -> String {
    format!("{:.2}", ns / 1000.0)
}

/// The markdown table of the latency report.
pub fn markdown_table(summaries: &[(Metric, Summary)]) -> String {
    let mut s = String::from(
        "| histogram | count | min | p50 | p90 | p99 | p99.9 | max | mean | stdev |\n",
    );
    s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (m, x) in summaries {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            m.name(),
            x.count,
            us(x.min_ns as f64),
            us(x.p50_ns as f64),
            us(x.p90_ns as f64),
            us(x.p99_ns as f64),
            us(x.p999_ns as f64),
            us(x.max_ns as f64),
            us(x.mean_ns),
            us(x.stdev_ns)
        ));
    }
    s
}
