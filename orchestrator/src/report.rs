//! Writing a run's results: `trajectory.csv` and `metrics.json` (both `sim`
//! and `launch`), and the latency report of a pipeline run
//! (written by [`crate::latency::report`]).

use std::path::Path;

use serde_json::json;

use crate::config::FlightConfig;
use crate::flight::Row;
use crate::record::{Finished, FlightRecord, RowSink};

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
        "controller": cfg.controller,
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
        record.push(*r);
    }
    write_flight(out, cfg, &mut record, error, mode)
}

/// Set once stdout turned out closed (`orchestrator sim | head`): nothing more is printed.
static STDOUT_CLOSED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Print to stdout; a closed pipe ends the printing quietly instead of
/// panicking (the run itself goes on and its files are written). Use
/// through [`say!`](crate::say).
pub fn say_fmt(args: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    use std::sync::atomic::Ordering;
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut o = std::io::stdout().lock();
    if o.write_fmt(args).and_then(|_| o.write_all(b"\n")).is_err() {
        // EPIPE or any other failure of stdout: stop printing, keep running.
        STDOUT_CLOSED.store(true, Ordering::Relaxed);
    }
}

/// `println!` that stops quietly on a closed stdout (see [`report::say_fmt`](crate::report::say_fmt)).
#[macro_export]
macro_rules! say {
    () => { $crate::report::say_fmt(format_args!("")) };
    ($($arg:tt)*) => { $crate::report::say_fmt(format_args!($($arg)*)) };
}
