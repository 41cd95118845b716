//! Writing a run's results: `trajectory.csv` and `metrics.json` (both `sim`
//! and `launch`), and the latency report of a pipeline run
//! (`latency.json`, `latency.md`, `latency.hlog`).

use std::path::Path;

use serde_json::json;

use crate::config::FlightConfig;
use crate::flight::Row;
use crate::latency;
use crate::pipeline::{Outcome, PROCESSES};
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

/// Write the latency report of a pipeline run; returns the markdown.
pub fn write_latency(
    out: &Path,
    cfg: &FlightConfig,
    o: &Outcome,
    started: std::time::SystemTime,
) -> std::io::Result<String> {
    let p = &cfg.pipeline;
    let summaries = o.latency.summaries();
    let mut hist = serde_json::Map::new();
    for (m, s) in &summaries {
        hist.insert(
            m.name().to_string(),
            serde_json::to_value(s).map_err(std::io::Error::other)?,
        );
    }
    let placement: serde_json::Map<String, serde_json::Value> = PROCESSES
        .iter()
        .zip(p.placement.cores.iter())
        .map(|(n, c)| (n.to_string(), json!(c)))
        .collect();
    let mode = if p.rate_hz.is_some() {
        "realtime"
    } else {
        "lockstep"
    };
    let ticks = o.rows.len();
    let complete = o.error.is_none();
    let doc = json!({
        "run_id": format!("{:016x}", o.run_id),
        "mode": mode,
        "rate_hz": p.rate_hz,
        "complete": complete,
        "error": o.error.as_ref().map(|e| e.to_string()),
        "error_noticed_monotonic_ns": o.error_noticed_ns,
        "ticks_planned": cfg.ticks(),
        "ticks_completed": ticks,
        "loop_wall_s": o.loop_s,
        "ticks_per_s": if o.loop_s > 0.0 { ticks as f64 / o.loop_s } else { 0.0 },
        "lost_samples": o.latency.lost_samples,
        "duplicate_samples": o.latency.duplicate_samples,
        "out_of_order_samples": o.latency.out_of_order_samples,
        "deadline_misses": o.latency.deadline_misses,
        "placement": placement,
        "placement_name": p.placement.to_string(),
        "wait_strategy": p.wait.to_string(),
        "cpu": latency::cpu_description(),
        "controller": cfg.controller,
        "observer": cfg.observer_kind(),
        "histograms": hist,
        "restarts": o.restarts,
        "memory": o.memory,
        "swap": cfg.swap,
    });
    std::fs::write(
        out.join("latency.json"),
        serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?,
    )?;
    let mut md = String::new();
    md.push_str(&format!(
        "## Latency report ({mode}{}){}\n\n",
        p.rate_hz.map(|r| format!(" at {r} Hz")).unwrap_or_default(),
        if complete { "" } else { " — INCOMPLETE" }
    ));
    if let Some(e) = &o.error {
        md.push_str(&format!("Run stopped early: {e}\n\n"));
    }
    md.push_str(&format!(
        "- machine: {}\n- placement (orchestrator, plant, estimator, controller): {}\n- wait strategy: {}\n- ticks: {ticks} of {} in {:.3} s ({:.0} ticks/s)\n- lost / duplicate / out-of-order samples: {} / {} / {}\n- deadline misses: {}\n\nAll times in microseconds.\n\n",
        latency::cpu_description(),
        p.placement,
        p.wait,
        cfg.ticks(),
        o.loop_s,
        if o.loop_s > 0.0 { ticks as f64 / o.loop_s } else { 0.0 },
        o.latency.lost_samples,
        o.latency.duplicate_samples,
        o.latency.out_of_order_samples,
        o.latency.deadline_misses,
    ));
    md.push_str(&latency::markdown_table(&summaries));
    if !o.restarts.is_empty() {
        md.push_str("\nRestarts:\n");
        for r in &o.restarts {
            md.push_str(&format!("- at tick {}: {}\n", r.tick, r.reason));
        }
    }
    if !o.memory.is_empty() {
        md.push_str(
            "\n| process | RSS after 1000 ticks [kB] | RSS at the end [kB] |\n|---|---:|---:|\n",
        );
        for m in &o.memory {
            md.push_str(&format!(
                "| {} | {} | {} |\n",
                m.process, m.rss_kb_start, m.rss_kb_end
            ));
        }
    }
    std::fs::write(out.join("latency.md"), &md)?;
    o.latency.write_hlog(&out.join("latency.hlog"), started)?;
    Ok(md)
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
