//! Writing a run's results: `trajectory.csv` and `metrics.json` (both `sim`
//! and `launch`), and the latency report of a pipeline run
//! (`latency.json`, `latency.md`, `latency.hlog`).

use std::path::Path;

use serde_json::json;

use crate::config::FlightConfig;
use crate::flight::Row;
use crate::metrics::{self, Metrics};
use crate::record;

/// Write `trajectory.csv` and `metrics.json`; return the metrics.
pub fn write_flight(
    out: &Path,
    cfg: &FlightConfig,
    rows: &[Row],
    error: Option<String>,
    mode: &str,
) -> std::io::Result<Metrics> {
    record::write_trajectory(&out.join("trajectory.csv"), rows)?;
    let m = metrics::compute(rows, cfg.dt_s);
    let doc = json!({
        "mode": mode,
        "scenario": cfg.scenario.name(),
        "controller": cfg.controller,
        "observer": cfg.observer_kind(),
        "seed": cfg.seed,
        "dt_s": cfg.dt_s,
        "ticks_planned": cfg.ticks(),
        "ticks_completed": rows.len(),
        "completed": error.is_none(),
        "error": error,
        "metrics": m,
        "config": cfg,
    });
    let text = serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?;
    std::fs::write(out.join("metrics.json"), text)?;
    Ok(m)
}
