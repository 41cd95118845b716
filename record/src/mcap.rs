//! `flight.mcap`: the flight as an MCAP log in the field's own encoding,
//! written by [`crate::mcap_file`]: protobuf messages in zstd-compressed
//! chunks, stamped with the simulated time `t_k` \[ns\] as log and publish
//! time. Foxglove opens it with no setup. The channels, their schemas and
//! the messages' bytes are [`crate::channels`]' (the live view serves the
//! same bytes); the reference path is logged once on `/trajectory` at t = 0.
//!
//! Every channel but `/timing` holds values of the deterministic flight, so
//! `sim` and `launch` write the same messages on them, and the same flight
//! gives the same file.
//!
//! Why its own writer ([`crate::mcap_file`]) rather than Foxglove's SDK
//! (`foxglove` crate) or the `mcap` crate's: on the recorder thread both
//! cost several times the flight loop's CPU per tick (channel and sink
//! lookups, a mutex and buffers per message in the SDK; small writes
//! through a streaming zstd encoder and maps per message in the crate).
//! [`crate::mcap_file`] has each `quadpipe.v1` message encoded in place in
//! the open chunk (no copy; the 3-D ones, one tick in ten, are copied once)
//! and compresses whole chunks on a thread of its own. `cargo run --release
//! -p quad-record --example log_backends` measures the three side by side
//! (docs/performance.md, *Cutting the log's CPU*).
//!
//! What keeps it cheap: the 3-D channels ([`Topic::SCENE`]) at
//! [`SCENE_RATE_HZ`] rather than every tick, and zstd at level
//! [`ZSTD_LEVEL`] in chunks of [`CHUNK_BYTES`] with a narrow search
//! ([`ZSTD_HASH_LOG`], [`ZSTD_MIN_MATCH`]); docs/performance.md, *Cutting
//! the log's CPU*, gives the instructions and bytes per tick. zstd's fast
//! levels are not monotonic on these records (random mantissas of doubles
//! among repeated headers): -6 and -7 give larger files than -8 for more CPU.
//!
//! Where it runs: on the log thread ([`crate::sink`]: the recorder hands it
//! each row), never the tick thread, and its compressing thread; both are
//! started by the recorder thread, so with its priority and CPUs. A
//! [`McapLog`] that no recorder thread took (a record finished before its
//! first row) is written where it is finished.
//!
//! Memory: at most three chunks of [`CHUNK_BYTES`] (one filling, one
//! queued, one being compressed) and, for the summary written at the end,
//! one index entry per finished chunk.

#[cfg(test)]
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

use crate::channels::{nanos, reference_line, Encoder, MessageOut, Topic};
pub use crate::channels::{quaternion_zyx, Streams};
use crate::mcap_file::Writer;
use quad_flight::Row;
use quad_latency::TickLatencies;

/// Target size of one chunk, before compression \[bytes\]. Foxglove and the
/// MCAP readers load one chunk at a time; larger chunks compress better.
pub const CHUNK_BYTES: usize = 256 << 10;
/// The chunks' zstd level (negative: zstd's fast levels; -10 skips ahead
/// faster than -8 through the random mantissas, where there is nothing to
/// find, for a few more bytes a tick: docs/performance.md, *Cutting the
/// log's CPU*).
pub const ZSTD_LEVEL: i32 = -10;
/// zstd's hash table at [`ZSTD_LEVEL`]: `2^12` entries, and matches of at
/// least [`ZSTD_MIN_MATCH`] bytes (`Writer::narrow_search`): records of
/// doubles have few long matches (headers, keys) among random mantissas,
/// where this narrower search finds the same ones in less compression
/// time, for slightly more bytes (docs/performance.md, *Scheduling the record*).
pub const ZSTD_HASH_LOG: u32 = 12;
/// See [`ZSTD_HASH_LOG`].
pub const ZSTD_MIN_MATCH: u32 = 5;
/// `/pose`, `/tf` and `/reference_pose` ([`Topic::SCENE`], the 3-D view's
/// channels) are written for the ticks at this rate of simulated time \[Hz\]
/// (every 10th tick at `dt = 1 ms`; every tick if `dt` is longer), the
/// live view's default rate: what the 3-D panel draws, while the values
/// they show are on `/state` and `/reference` at every tick.
pub const SCENE_RATE_HZ: f64 = 100.0;

/// The MCAP writer and what a message needs besides its bytes.
struct Channels {
    writer: Writer<BufWriter<File>>,
    /// The MCAP channel id of each [`Topic`] (by [`Topic::index`]), if the log has it.
    ids: [Option<u16>; Topic::ALL.len()],
    /// The last sequence number written on each (from 1, as the SDK counts).
    seq: [u32; Topic::ALL.len()],
    /// The first write error; nothing is written after it.
    error: Option<io::Error>,
    messages: u64,
}

impl Channels {
    fn write(&mut self, topic: Topic, t_ns: u64, data: &[u8]) {
        At { c: self, t_ns }.put_bytes(topic, data);
    }
}

/// The channels at one log time: where a tick's messages are encoded, in
/// place in the open chunk.
struct At<'a> {
    c: &'a mut Channels,
    t_ns: u64,
}

impl MessageOut for At<'_> {
    fn put(&mut self, topic: Topic, max_len: usize, fill: impl FnOnce(&mut [u8]) -> usize) {
        let c = &mut *self.c;
        let i = topic.index();
        let (Some(channel_id), None) = (c.ids[i], &c.error) else {
            return;
        };
        c.seq[i] += 1;
        match c
            .writer
            .write_with(channel_id, c.seq[i], self.t_ns, max_len, fill)
        {
            Ok(()) => c.messages += 1,
            Err(e) => c.error = Some(e),
        }
    }
}

/// `flight.mcap`, written while the flight runs (on the log thread).
pub struct McapLog {
    /// `None` once finished.
    channels: Option<Channels>,
    encoder: Encoder,
    /// The 3-D channels are written every `scene_stride`-th tick.
    scene_stride: u64,
    path: PathBuf,
}

impl McapLog {
    /// Create `path` for a flight of control period `dt_s` \[s\], declare its
    /// channels and log the reference path `path_m` (points in `world` \[m\])
    /// on `/trajectory` at t = 0.
    pub fn create(
        path: &Path,
        streams: Streams,
        path_m: &[[f64; 3]],
        dt_s: f64,
    ) -> io::Result<Self> {
        let mut log = Self::with_level(path, streams, path_m, ZSTD_LEVEL, CHUNK_BYTES)?;
        log.scene_stride = crate::channels::stride(SCENE_RATE_HZ, dt_s);
        if let Some(c) = &mut log.channels {
            c.writer.narrow_search(ZSTD_HASH_LOG, ZSTD_MIN_MATCH)?;
        }
        Ok(log)
    }

    /// [`McapLog::create`] with chunks of `chunk_bytes` at zstd level
    /// `level` (0: zstd's default, 3; negative: its fast levels), the 3-D
    /// channels on every tick (see [`McapLog::with_scene_stride`]).
    pub fn with_level(
        path: &Path,
        streams: Streams,
        path_m: &[[f64; 3]],
        level: i32,
        chunk_bytes: usize,
    ) -> io::Result<Self> {
        let library = concat!("quadpipe ", env!("CARGO_PKG_VERSION"));
        let file = BufWriter::with_capacity(1 << 16, File::create(path)?);
        let mut writer = Writer::new(file, library, level, chunk_bytes)?;
        let descriptors = crate::proto::descriptor_set();
        let mut ids = [None; Topic::ALL.len()];
        let mut schemas: Vec<(String, u16)> = Vec::new();
        for topic in Topic::of(streams) {
            let schema_id = match topic.schema(&descriptors) {
                // One schema record per schema (/pose and /reference_pose share one).
                Some(s) => match schemas.iter().find(|(name, _)| *name == s.name) {
                    Some((_, id)) => *id,
                    None => {
                        let id = writer.add_schema(&s.name, &s.encoding, &s.data)?;
                        schemas.push((s.name, id));
                        id
                    }
                },
                None => 0,
            };
            ids[topic.index()] = Some(writer.add_channel(schema_id, topic.name(), "protobuf")?);
        }
        let mut log = McapLog {
            channels: Some(Channels {
                writer,
                ids,
                seq: [0; Topic::ALL.len()],
                error: None,
                messages: 0,
            }),
            encoder: Encoder::new(),
            scene_stride: 1,
            path: path.to_path_buf(),
        };
        let line = reference_line(path_m);
        if let Some(c) = &mut log.channels {
            log.encoder
                .path(&line, &mut |topic, data| c.write(topic, 0, data));
            c.messages = 0;
        }
        Ok(log)
    }

    /// Write the 3-D channels every `stride`-th tick (from tick 0).
    pub fn with_scene_stride(mut self, stride: u64) -> Self {
        self.scene_stride = stride.max(1);
        self
    }

    /// Messages written so far (the `/trajectory` line not counted).
    pub fn messages(&self) -> u64 {
        self.channels.as_ref().map_or(0, |c| c.messages)
    }

    /// Write the messages of one tick's row on every flight channel (the
    /// 3-D ones if the tick is one of theirs).
    pub fn push(&mut self, r: &Row) {
        if let Some(c) = &mut self.channels {
            let t = nanos(r.t_s);
            let scene = r.tick.is_multiple_of(self.scene_stride);
            self.encoder.row_into(r, scene, &mut At { c, t_ns: t });
        }
    }

    /// Write tick `tick`'s hop and compute times at `t_s` \[s\] (`launch`); a
    /// log without the timing channel ignores them.
    pub fn push_latencies(&mut self, tick: u64, t_s: f64, l: &TickLatencies) {
        if let Some(c) = &mut self.channels {
            let t = nanos(t_s);
            self.encoder
                .latencies(tick, l, &mut |topic, data| c.write(topic, t, data));
        }
    }

    /// Close the last chunk, write the summary (indexes, statistics) and
    /// flush; later messages are ignored. A flight that failed still gets a
    /// complete file of the ticks it flew.
    pub fn finish(&mut self) -> io::Result<()> {
        let path = self.path.display();
        let err = |e: &dyn std::fmt::Display| io::Error::other(format!("writing {path}: {e}"));
        let Some(mut c) = self.channels.take() else {
            return Ok(());
        };
        if let Some(e) = c.error.take() {
            return Err(err(&e));
        }
        c.writer.finish().map(drop).map_err(|e| err(&e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_flight::config::{self, parse_set, Overrides, Scenario};
    use quad_latency::Metric;

    /// A log written here reads back, CRCs checked, with the `mcap` crate's
    /// reader: the same bytes, topics, schemas, sequences and times as the
    /// encoder gives, every message once, and a summary that indexes them.
    #[test]
    fn the_log_reads_back_with_the_mcap_crate_message_for_message() {
        let o = Overrides {
            scenario: Some(Scenario::C),
            config_file: None,
            sets: vec![parse_set("duration_s=3").expect("set")],
        };
        let cfg = config::load(&o).expect("config");
        let (rows, err) = quad_flight::run(&cfg);
        assert!(err.is_none());
        let dir = std::env::temp_dir().join(format!("record-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("flight.mcap");
        let path_m = crate::reference_path(&cfg);
        // Small chunks: many of them, and messages of one tick across two.
        let mut log = McapLog::with_level(&path, Streams::FlightAndTiming, &path_m, 1, 20_000)
            .expect("create")
            .with_scene_stride(10);
        let mut want: Vec<(&str, u64, Vec<u8>)> = Vec::new();
        let mut enc = Encoder::new();
        enc.path(&reference_line(&path_m), &mut |t, d| {
            want.push((t.name(), 0, d.to_vec()))
        });
        let mut l = TickLatencies::default();
        for r in &rows {
            log.push(r);
            l.set(Metric::EndToEnd, 1000 + r.tick);
            log.push_latencies(r.tick, r.t_s, &l);
            let t = nanos(r.t_s);
            let scene = r.tick % 10 == 0;
            enc.row(r, scene, &mut |topic, d| {
                want.push((topic.name(), t, d.to_vec()))
            });
            enc.latencies(r.tick, &l, &mut |topic, d| {
                want.push((topic.name(), t, d.to_vec()))
            });
        }
        // 3000 ticks: six messages each, and the three 3-D ones on 300.
        assert_eq!(log.messages(), rows.len() as u64 * 6 + 300 * 3);
        assert_eq!(want.len() as u64, log.messages() + 1);
        log.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        let opts = mcap::read::Options::ValidateChunkCrcs.into();
        let mut seq: BTreeMap<String, u32> = BTreeMap::new();
        let mut got = 0;
        for (m, w) in mcap::MessageStream::new_with_options(&bytes, opts)
            .expect("stream")
            .zip(&want)
        {
            let m = m.expect("a message");
            assert_eq!((m.channel.topic.as_str(), m.log_time), (w.0, w.1));
            assert_eq!((m.publish_time, &m.data[..]), (w.1, &w.2[..]));
            let s = seq.entry(m.channel.topic.clone()).or_insert(0);
            *s += 1;
            assert_eq!(m.sequence, *s, "{}", w.0);
            let schema = m.channel.schema.as_ref().expect("a schema");
            assert_eq!(schema.encoding, "protobuf");
            assert_eq!(m.channel.message_encoding, "protobuf");
            got += 1;
        }
        assert_eq!(got, want.len());
        let s = mcap::Summary::read(&bytes)
            .expect("summary")
            .expect("has one");
        let stats = s.stats.clone().expect("statistics");
        assert_eq!(stats.message_count, want.len() as u64);
        assert_eq!((stats.channel_count, stats.schema_count), (10, 9));
        assert_eq!(stats.chunk_count as usize, s.chunk_indexes.len());
        assert!(
            s.chunk_indexes.len() > 10,
            "{} chunks",
            s.chunk_indexes.len()
        );
        let mut indexed = 0;
        for ci in &s.chunk_indexes {
            indexed += s.stream_chunk(&bytes, ci).expect("chunk").count();
            let mi = s.read_message_indexes(&bytes, ci).expect("message indexes");
            assert!(!mi.is_empty());
        }
        assert_eq!(indexed, want.len());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
