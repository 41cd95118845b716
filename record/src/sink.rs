//! [`FlightRecord`]: where `sim` and `launch` put each tick's row. The row
//! goes to `trajectory.csv` at once (through a 1 MiB buffer), into the
//! incremental metrics ([`quad_flight::metrics::Accumulator`]) and into the
//! bounded plot series ([`Decimated`]); nothing grows with the flight.
//!
//! Writer: a buffered writer on the recording thread, between ticks (the
//! row is formatted into a reused line; a `write` of 1 MiB every ~1300 rows). A
//! writer thread with a bounded queue of 4096 rows was measured against it
//! (issue 8; `launch --scenario B --rate 1000 --duration 20` start jitter,
//! `launch --scenario B` lockstep, two runs each on a loaded 2-core machine):
//! tick-start jitter p99 4.4-4.7 ms either way (the machine's load, not the
//! record), lockstep 21.6-21.8 k ticks/s inline against 20.3-21.0 k with the
//! thread, which competes with the stages for the cores. So: inline.
//!
//! `flight.mcap` ([`super::mcap`], [`FlightRecord::with_mcap`]) is written
//! the same way: each row's messages go into the open 8 MiB chunk on the
//! recording thread, and `launch` adds each tick's hop and compute times
//! ([`FlightRecord::push_latencies`]).

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use super::csv::{format_row, header};
use super::mcap::{McapLog, Streams};
use super::Decimated;
use quad_flight::metrics::{Accumulator, Metrics};
use quad_flight::Row;
use quad_flight::RowSink;
use quad_latency::TickLatencies;

/// What a finished record gives back.
#[derive(Debug, Clone)]
pub struct Finished {
    /// Rows recorded.
    pub ticks: u64,
    pub metrics: Metrics,
    /// A bounded, evenly decimated copy of the rows for the figures.
    pub plot_rows: Vec<Row>,
}

/// The streaming flight record of one run.
pub struct FlightRecord {
    core: Core,
    len: u64,
    finished: bool,
}

/// File, metrics and plot rows: where the rows end up.
struct Core {
    /// `trajectory.csv` and the path it was opened at; `None`: rows are not written.
    file: Option<(io::BufWriter<std::fs::File>, PathBuf)>,
    line: String,
    metrics: Accumulator,
    plot: Decimated,
    /// `flight.mcap`, when asked for.
    mcap: Option<McapLog>,
    /// Control period [s] (the time of a tick's latencies).
    dt_s: f64,
    /// The first write error; later rows are not written, [`FlightRecord::finish`] reports it.
    error: Option<io::Error>,
}

impl Core {
    fn push(&mut self, r: &Row) {
        if let (Some((w, _)), None) = (&mut self.file, &self.error) {
            self.line.clear();
            format_row(r, &mut self.line);
            if let Err(e) = w.write_all(self.line.as_bytes()) {
                self.error = Some(e);
            }
        }
        if let Some(m) = &mut self.mcap {
            m.push(r);
        }
        self.metrics.push(r);
        self.plot.push(r);
    }
}

impl FlightRecord {
    /// Create `path` (`trajectory.csv`) and write its header.
    pub fn create(path: &Path, dt_s: f64) -> io::Result<Self> {
        let f = std::fs::File::create(path)?;
        let mut w = io::BufWriter::with_capacity(1 << 20, f);
        writeln!(w, "{}", header().join(","))?;
        let mut r = Self::without_file(dt_s);
        r.core.file = Some((w, path.to_path_buf()));
        Ok(r)
    }

    /// A record that keeps the metrics and the plot rows but writes no file
    /// (the bench's runs).
    pub fn without_file(dt_s: f64) -> Self {
        FlightRecord {
            core: Core {
                file: None,
                line: String::with_capacity(1024),
                metrics: Accumulator::new(dt_s),
                plot: Decimated::new(),
                mcap: None,
                dt_s,
                error: None,
            },
            len: 0,
            finished: false,
        }
    }

    /// Also write `path` (`flight.mcap`) with `streams`, while the flight
    /// runs. The error does not repeat the path (the caller names it).
    pub fn with_mcap(mut self, path: &Path, streams: Streams) -> io::Result<Self> {
        self.core.mcap = Some(McapLog::create(path, streams)?);
        Ok(self)
    }

    /// Record tick `tick`'s hop and compute times (`launch`: into
    /// `flight.mcap`'s timing channel; nothing without one).
    pub fn push_latencies(&mut self, tick: u64, l: TickLatencies) {
        if let (Some(m), false) = (&mut self.core.mcap, self.finished) {
            m.push_latencies(tick, quad_common::tick_time(tick, self.core.dt_s), &l);
        }
    }

    /// Rows recorded so far.
    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Flush the files and compute the metrics. Rows pushed after this are ignored.
    pub fn finish(&mut self) -> io::Result<Finished> {
        self.finished = true;
        let core = &mut self.core;
        let mcap = core.mcap.as_mut().map_or(Ok(()), McapLog::finish);
        if let Some((w, path)) = &mut core.file {
            if core.error.is_none() {
                if let Err(e) = w.flush() {
                    core.error = Some(e);
                }
            }
            if let Some(e) = core.error.take() {
                return Err(io::Error::new(
                    e.kind(),
                    format!("writing {}: {e}", path.display()),
                ));
            }
        }
        mcap?;
        Ok(Finished {
            ticks: self.len,
            metrics: core.metrics.finish(),
            plot_rows: std::mem::take(&mut core.plot).into_rows(),
        })
    }
}

impl RowSink for FlightRecord {
    /// Append the row to the file, the metrics and the plot series. A write
    /// error is kept for [`FlightRecord::finish`] (the flight itself goes on).
    fn push(&mut self, r: Row) {
        if self.finished {
            return;
        }
        self.core.push(&r);
        self.len += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_flight::config::{self, parse_set, Overrides, Scenario};

    #[test]
    fn a_record_streams_the_rows_to_a_file_that_reads_back_to_the_same_metrics() {
        let o = Overrides {
            scenario: Some(Scenario::C),
            config_file: None,
            sets: vec![parse_set("duration_s=3").expect("set")],
        };
        let cfg = config::load(&o).expect("config");
        let (rows, err) = quad_flight::run(&cfg);
        assert!(err.is_none());
        let dir = std::env::temp_dir().join(format!("record-sink-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("trajectory.csv");
        let mut rec = FlightRecord::create(&path, cfg.dt_s).expect("create");
        for r in &rows {
            rec.push(*r);
        }
        let fin = rec.finish().expect("finish");
        assert_eq!(fin.ticks, rows.len() as u64);
        assert_eq!(
            fin.plot_rows.len(),
            rows.len(),
            "3000 rows are under the plot capacity"
        );
        let back: Vec<Row> = crate::read_rows(&path)
            .expect("open")
            .collect::<io::Result<_>>()
            .expect("rows");
        assert_eq!(back.len(), rows.len());
        let m = quad_flight::metrics::compute(&back, cfg.dt_s);
        assert_eq!(
            serde_json::to_string(&m).expect("json"),
            serde_json::to_string(&fin.metrics).expect("json")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
