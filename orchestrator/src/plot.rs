//! Plots of a results folder (to be written).

use std::path::PathBuf;
use std::process::ExitCode;

/// `orchestrator plot DIR`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// A folder written by `sim` or `launch`.
    pub dir: PathBuf,
}

pub fn cli(_a: &PlotArgs) -> ExitCode {
    eprintln!("error: plot is not written yet");
    ExitCode::from(1)
}
