//! `orchestrator plot DIR`: (re)draw the figures of a folder written by `sim` or `launch`.

use std::path::PathBuf;

use crate::error::CliError;
use crate::say;

/// `orchestrator plot DIR`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// A folder written by `sim` or `launch`.
    pub dir: PathBuf,
}

/// Draw everything that can be drawn for `a.dir`; print the files written.
pub fn cli(a: &PlotArgs) -> Result<(), CliError> {
    let traj = a.dir.join("trajectory.csv");
    if !traj.is_file() {
        return Err(CliError::Usage(format!(
            "{} has no trajectory.csv (not a folder written by sim or launch)",
            a.dir.display()
        )));
    }
    let mut files = quad_plot::read_dir_rows(&a.dir).and_then(|rows| {
        quad_plot::write_flight_plots(&a.dir, &quad_plot::dir_label(&a.dir), &rows)
    })?;
    let latency = quad_plot::write_latency_plots(&a.dir).map(|mut f| files.append(&mut f));
    for f in &files {
        say!("wrote {}", f.display());
    }
    Ok(latency?)
}
