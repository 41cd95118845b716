//! The orchestrator's library: configuration (parsed and validated once,
//! here, at the edge), the in-process flight loop that steps the very same
//! stage libraries the processes run, the trajectory writer and the metrics.

pub mod bench;
pub mod cli;
pub mod compare;
pub mod config;
pub mod error;
pub mod flight;
pub mod latency;
pub mod metrics;
pub mod pipeline;
pub mod plot;
pub mod progress;
pub mod record;
pub mod report;
pub mod stall;
pub mod sweep;

/// A progress bar on a terminal, nothing otherwise (see [`progress`]).
pub fn progress_bar(total: u64, label: &str) -> progress::Progress {
    progress::Progress::new(total, label)
}
