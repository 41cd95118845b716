//! `flight.mcap`: the flight as an MCAP log in the field's own encoding,
//! written with Foxglove's SDK (`foxglove` crate): protobuf messages in
//! zstd-compressed chunks, stamped with the simulated time `t_k` [ns] as log
//! and publish time. Foxglove opens it with no setup. The channels and their
//! schemas are [`crate::channels`]'; the reference path is logged once on
//! `/trajectory` at t = 0.
//!
//! Every channel but `/timing` holds values of the deterministic flight, so
//! `sim` and `launch` write the same messages on them, and the same flight
//! gives the same file.
//!
//! Why the SDK and not the `mcap` crate alone: it brings the `foxglove.*`
//! protobuf schemas (the same descriptors the app knows), one set of
//! channels for the file and the live WebSocket view, and the same zstd
//! writer underneath (it is built on the `mcap` crate). Measured on main's
//! content (issue 17): the SDK's protobuf in zstd chunks 709 B/tick, the
//! project's own messages in zstd chunks 919 B/tick, JSON uncompressed 3204.
//!
//! Where it runs: on the recorder thread ([`crate::sink`]), never the tick
//! thread; zstd compresses as the chunk fills, on that thread
//! (`compression_threads(0)`: no worker threads of its own). Each logger is
//! its own Foxglove [`Context`], so two flights in one process never mix.
//!
//! Memory: one open chunk (compressed as it is written) and, for the summary
//! written at the end, one index entry per finished chunk ([`CHUNK_BYTES`]).

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use foxglove::{Context, McapCompression, McapWriteOptions, McapWriterHandle};

pub use crate::channels::{quaternion_zyx, Streams};
use crate::channels::{reference_line, FlightChannels};
use quad_flight::Row;
use quad_latency::TickLatencies;

/// Target size of one chunk, before compression [bytes]. Foxglove and the
/// MCAP readers load one chunk at a time; larger chunks compress better.
const CHUNK_BYTES: u64 = 2 << 20;

/// The file under the MCAP writer: keeps the first write error, which the
/// SDK only logs, for [`McapLog::finish`] to report.
struct Watched {
    file: BufWriter<File>,
    error: Arc<Mutex<Option<io::Error>>>,
}

impl Watched {
    fn keep<T>(&self, r: io::Result<T>) -> io::Result<T> {
        if let Err(e) = &r {
            if let Ok(mut first) = self.error.lock() {
                first.get_or_insert_with(|| io::Error::new(e.kind(), e.to_string()));
            }
        }
        r
    }
}

impl Write for Watched {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let r = self.file.write(buf);
        self.keep(r)
    }
    fn flush(&mut self) -> io::Result<()> {
        let r = self.file.flush();
        self.keep(r)
    }
}

impl Seek for Watched {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let r = self.file.seek(pos);
        self.keep(r)
    }
}

/// `flight.mcap`, written while the flight runs (on the recorder thread).
pub struct McapLog {
    /// The log's own Foxglove context: its channels log only while it lives.
    _ctx: Arc<Context>,
    /// `None` once finished.
    writer: Option<McapWriterHandle<Watched>>,
    error: Arc<Mutex<Option<io::Error>>>,
    path: PathBuf,
    channels: FlightChannels,
    /// Messages logged while the file was open.
    messages: u64,
}

impl McapLog {
    /// Create `path`, declare its channels and log the reference path
    /// `path_m` (points in `world` [m]) on `/trajectory` at t = 0.
    pub fn create(path: &Path, streams: Streams, path_m: &[[f64; 3]]) -> io::Result<Self> {
        let error = Arc::new(Mutex::new(None));
        let file = Watched {
            file: BufWriter::with_capacity(1 << 16, File::create(path)?),
            error: error.clone(),
        };
        let ctx = Context::new();
        let opts = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(CHUNK_BYTES))
            .profile("");
        let writer = ctx
            .mcap_writer_with_options(opts)
            .create(file)
            .map_err(io::Error::other)?;
        let channels = FlightChannels::new(&ctx, streams)?;
        channels.log_path(&reference_line(path_m), 0);
        Ok(McapLog {
            _ctx: ctx,
            writer: Some(writer),
            error,
            path: path.to_path_buf(),
            channels,
            messages: 0,
        })
    }

    /// Messages written so far (the `/trajectory` line not counted).
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Write the messages of one tick's row on every flight channel.
    pub fn push(&mut self, r: &Row) {
        self.messages += self.channels.log_row(r);
    }

    /// Write tick `tick`'s hop and compute times (`launch`); a log without
    /// the timing channel ignores them.
    pub fn push_latencies(&mut self, tick: u64, t_s: f64, l: &TickLatencies) {
        self.messages += self.channels.log_latencies(tick, t_s, l);
    }

    /// Close the last chunk, write the summary (indexes, statistics) and
    /// flush; later messages are ignored. A flight that failed still gets a
    /// complete file of the ticks it flew.
    pub fn finish(&mut self) -> io::Result<()> {
        let path = self.path.display();
        let err = |e: &dyn std::fmt::Display| io::Error::other(format!("writing {path}: {e}"));
        let Some(w) = self.writer.take() else {
            return Ok(());
        };
        let mut file = w.close().map_err(|e| err(&e))?;
        file.flush().map_err(|e| err(&e))?;
        let first = self.error.lock().ok().and_then(|mut e| e.take());
        match first {
            Some(e) => Err(err(&e)),
            None => Ok(()),
        }
    }
}
