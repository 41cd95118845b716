//! One module per subcommand, named after it (`check_latency` is
//! `orchestrator check-latency`); each turns its arguments into a validated
//! config, calls the libraries and prints what they did. Shared here: the
//! output folder, the flight record and the plots next to the results.

pub mod bench;
pub mod check_clean;
pub mod check_latency;
pub mod compare;
pub mod compare_cost;
pub mod compare_latency;
pub mod cost;
pub mod launch;
pub mod live;
pub mod merge;
pub mod plot;
pub mod sim;
pub mod sweep;
pub mod sweep_status;
pub mod wire_schema;

use std::path::Path;

use quad_flight::config::FlightConfig;
use quad_record::{FlightRecord, Streams};

use crate::error::CliError;
use crate::say;

/// What a run's first line says of its flight: `scenario B controller
/// nsmc observer smo seed 1` (each by its config name).
pub fn run_header(cfg: &FlightConfig) -> String {
    format!(
        "scenario {} controller {} observer {} seed {}",
        cfg.scenario.name(),
        cfg.controller_label(),
        cfg.observer_label(),
        cfg.seed
    )
}

/// Make sure the output folder exists and is writable before anything runs.
pub fn prepare_out(out: &Path) -> Result<(), CliError> {
    let refused = |what| {
        move |source| CliError::Output {
            path: out.to_path_buf(),
            what,
            source,
        }
    };
    std::fs::create_dir_all(out).map_err(refused("cannot create folder"))?;
    let probe = out.join(".write-test");
    std::fs::write(&probe, b"").map_err(refused("folder is not writable"))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// Open `out/trajectory.csv` (and `out/flight.mcap` unless `record.mcap`
/// is off) for the rows as they are flown.
pub fn create_record(
    out: &Path,
    cfg: &FlightConfig,
    streams: Streams,
) -> Result<FlightRecord, CliError> {
    let path = out.join("trajectory.csv");
    let record = FlightRecord::create(&path, cfg.dt_s).map_err(CliError::write(path))?;
    if !cfg.record.mcap {
        return Ok(record);
    }
    let path = out.join("flight.mcap");
    record
        .with_mcap(&path, streams, cfg)
        .map_err(CliError::write(path))
}

/// Draw the plots next to the results from the record's decimated rows; a
/// missing font only warns (the numbers are written already).
pub fn plots(out: &Path, cfg: &FlightConfig, rows: &[quad_flight::Row], latency: bool) {
    let label = quad_plot::run_label(cfg);
    let mut files = match quad_plot::write_flight_plots(out, &label, rows) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("warning: no plots: {e}");
            return;
        }
    };
    if latency {
        match quad_plot::write_latency_plots(out) {
            Ok(mut f) => files.append(&mut f),
            Err(e) => eprintln!("warning: no latency plots: {e}"),
        }
    }
    say!("wrote {} plots to {}", files.len(), out.display());
}
