//! Writing a run's results: `trajectory.csv` and `metrics.json` (both `sim`
//! and `launch`; the latency report of a pipeline run is `quad_pipeline::report`).

use std::path::Path;

use serde_json::json;

use quad_flight::config::FlightConfig;
use quad_flight::{Row, RowSink};

use crate::{Finished, FlightRecord};

/// Finish the flight record (`trajectory.csv`, written while flying) and
/// write `metrics.json`; return what the record gives back.
pub fn write_flight(
    out: &Path,
    cfg: &FlightConfig,
    record: &mut FlightRecord,
    error: Option<String>,
    mode: &str,
) -> std::io::Result<Finished> {
    let fin = record.finish()?;
    let doc = json!({
        "mode": mode,
        "scenario": cfg.scenario.name(),
        "controller": cfg.controller_label(),
        "observer": cfg.observer_kind(),
        "seed": cfg.seed,
        "dt_s": cfg.dt_s,
        "ticks_planned": cfg.ticks(),
        "ticks_completed": fin.ticks,
        "completed": error.is_none(),
        "error": error,
        "metrics": fin.metrics,
        "config": cfg,
    });
    let text = serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?;
    std::fs::write(out.join("metrics.json"), text)?;
    Ok(fin)
}

/// [`write_flight`] of rows held in memory (tests, short flights): records
/// them through the same [`FlightRecord`].
pub fn write_flight_rows(
    out: &Path,
    cfg: &FlightConfig,
    rows: &[Row],
    error: Option<String>,
    mode: &str,
) -> std::io::Result<Finished> {
    let mut record = FlightRecord::create(&out.join("trajectory.csv"), cfg.dt_s)?;
    for r in rows {
        record.push(r);
    }
    write_flight(out, cfg, &mut record, error, mode)
}
