//! Controller comparison (to be written).

use std::process::ExitCode;

/// `orchestrator compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareArgs {}

pub fn cli(_a: &CompareArgs) -> ExitCode {
    eprintln!("error: compare is not written yet");
    ExitCode::from(1)
}
