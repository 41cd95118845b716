//! The flight log's writers measured side by side on one flight: the recorder thread's CPU time per tick and the file's bytes per
//! tick for the same messages ([`quad_record::channels::Encoder`]'s bytes)
//! written by
//!
//! * Foxglove's SDK (`foxglove` crate): raw channels on a context with an
//!   MCAP sink, zstd level 3 (its default) and 1;
//! * the `mcap` crate's writer, zstd level 1;
//! * quadpipe's own writer ([`quad_record::mcap_file`], what `flight.mcap`
//!   is written with), zstd levels 1 to -7, chunk sizes and 3-D rates;
//!
//! and `trajectory.csv`'s row formatting with `std::fmt` and with `zmij`
//! (what `trajectory.csv` is written with).
//!
//!     cargo run --release -p quad-record --example log_backends [-- RUNS [SECONDS [NAME]]]
//!
//! Scenario B, 30 s (30 000 ticks) by default; the best of RUNS (3) runs;
//! only the writers whose name contains NAME if given.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{BufWriter, Write as _};
use std::path::Path;
use std::sync::Arc;

use foxglove::{Context, McapCompression, McapWriteOptions, PartialMetadata, RawChannel};
use quad_flight::config::{self, parse_set, Overrides, Scenario};
use quad_flight::Row;
use quad_record::channels::{Encoder, Streams, Topic};
use quad_record::{reference_path, McapLog};

/// One writer to measure.
enum Case {
    /// Foxglove's SDK at this zstd level.
    Sdk(u32),
    /// The `mcap` crate's writer at this zstd level.
    Crate(u32),
    /// quadpipe's writer at this zstd level, with chunks of this many
    /// bytes, the 3-D channels every this many ticks.
    Own(i32, usize, u64),
    CsvStd,
    CsvZmij,
}

/// CPU time [s] of `clock`: the calling thread's or the process's.
fn cpu_s(clock: libc::clockid_t) -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a valid pointer to a timespec.
    unsafe { libc::clock_gettime(clock, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

fn thread_cpu_s() -> f64 {
    cpu_s(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// All threads' (the writer's own threads too).
fn process_cpu_s() -> f64 {
    cpu_s(libc::CLOCK_PROCESS_CPUTIME_ID)
}

fn nanos(t_s: f64) -> u64 {
    (t_s * 1e9).round() as u64
}

/// Foxglove's SDK: the same bytes logged on raw channels of a context whose sink is the file.
fn sdk(rows: &[Row], file: &Path, level: u32) {
    let ctx = Context::new();
    let opts = McapWriteOptions::new()
        .compression(Some(McapCompression::Zstd))
        .compression_level(level)
        .compression_threads(0)
        .chunk_size(Some(2 << 20))
        .profile("");
    let w = BufWriter::with_capacity(1 << 16, std::fs::File::create(file).expect("create"));
    let writer = ctx
        .mcap_writer_with_options(opts)
        .create(w)
        .expect("sdk writer");
    let d = quad_record::proto::descriptor_set();
    let channels: Vec<Arc<RawChannel>> = Topic::of(Streams::Flight)
        .map(|t| {
            ctx.channel_builder(t.name())
                .message_encoding("protobuf")
                .schema(t.schema(&d))
                .build_raw()
                .expect("channel")
        })
        .collect();
    let mut enc = Encoder::new();
    for r in rows {
        let t = nanos(r.t_s);
        enc.row(r, true, &mut |topic, data| {
            channels[topic.index()].log_with_meta(data, PartialMetadata::with_log_time(t));
        });
    }
    writer.close().expect("close").flush().expect("flush");
}

/// The `mcap` crate's writer.
fn mcap_crate(rows: &[Row], file: &Path, level: u32) {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(level)
        .compression_threads(0)
        .chunk_size(Some(1 << 20))
        .profile("");
    let w = BufWriter::with_capacity(1 << 16, std::fs::File::create(file).expect("create"));
    let mut w = opts.create(w).expect("mcap writer");
    let d = quad_record::proto::descriptor_set();
    let mut ids = [0u16; Topic::ALL.len()];
    for t in Topic::of(Streams::Flight) {
        let s = t.schema(&d).expect("schema");
        let schema = w.add_schema(&s.name, &s.encoding, &s.data).expect("schema");
        ids[t.index()] = w
            .add_channel(schema, t.name(), "protobuf", &BTreeMap::new())
            .expect("channel");
    }
    let mut seq = [0u32; Topic::ALL.len()];
    let mut enc = Encoder::new();
    for r in rows {
        let t = nanos(r.t_s);
        enc.row(r, true, &mut |topic, data| {
            let i = topic.index();
            seq[i] += 1;
            let header = mcap::records::MessageHeader {
                channel_id: ids[i],
                sequence: seq[i],
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, data).expect("write");
        });
    }
    w.finish().expect("finish");
}

/// quadpipe's writer, as `flight.mcap` is written.
fn own(rows: &[Row], file: &Path, level: i32, path_m: &[[f64; 3]], chunk: usize, scene: u64) {
    let mut log = McapLog::with_level(file, Streams::Flight, path_m, level, chunk)
        .expect("log")
        .with_scene_stride(scene);
    for r in rows {
        log.push(r);
    }
    log.finish().expect("finish");
}

/// `trajectory.csv`'s rows formatted with `std::fmt`.
fn csv_std(rows: &[Row], file: &Path) {
    let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(file).expect("create"));
    let mut line = String::new();
    for r in rows {
        line.clear();
        let _ = write!(line, "{},{}", r.tick, r.t_s);
        let fields = r.truth.iter().chain(&r.est.angles).chain(&r.est.rates);
        let fields = fields.chain(&r.meas.angles).chain(&r.cmd.u);
        let fields = fields.chain([&r.omega]).chain(&r.reference.pos);
        for v in fields.chain(&r.cmd.angle_ref).chain(&r.cmd.sliding) {
            let _ = write!(line, ",{v}");
        }
        line.push('\n');
        w.write_all(line.as_bytes()).expect("write");
    }
    w.flush().expect("flush");
}

/// `trajectory.csv`'s rows as [`quad_record::format_row`] writes them.
fn csv_zmij(rows: &[Row], file: &Path) {
    let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(file).expect("create"));
    let mut line = String::new();
    for r in rows {
        line.clear();
        quad_record::format_row(r, &mut line);
        w.write_all(line.as_bytes()).expect("write");
    }
    w.flush().expect("flush");
}

/// The writers measured, by name.
fn cases() -> Vec<(&'static str, Case)> {
    const MIB: usize = 1 << 20;
    const KIB256: usize = 256 << 10;
    vec![
        ("Foxglove SDK, zstd 3 (its default)", Case::Sdk(3)),
        ("Foxglove SDK, zstd 1", Case::Sdk(1)),
        ("mcap crate, zstd 1", Case::Crate(1)),
        ("own writer, zstd 1", Case::Own(1, MIB, 1)),
        ("own writer, zstd -1", Case::Own(-1, MIB, 1)),
        ("own writer, zstd -2", Case::Own(-2, MIB, 1)),
        ("own writer, zstd -3", Case::Own(-3, MIB, 1)),
        (
            "own writer, zstd 1, 256 KiB chunks",
            Case::Own(1, KIB256, 1),
        ),
        (
            "own writer, zstd -1, 256 KiB chunks",
            Case::Own(-1, KIB256, 1),
        ),
        ("own, 3-D 1/10, zstd -1", Case::Own(-1, MIB, 10)),
        ("own, 3-D 1/10, zstd -3", Case::Own(-3, MIB, 10)),
        ("own, 3-D 1/10, zstd -5", Case::Own(-5, MIB, 10)),
        ("own, 3-D 1/10, zstd -1, 256 KiB", Case::Own(-1, KIB256, 10)),
        ("own, 3-D 1/10, zstd -3, 256 KiB", Case::Own(-3, KIB256, 10)),
        ("own, 3-D 1/10, zstd -5, 256 KiB", Case::Own(-5, KIB256, 10)),
        ("own, 3-D 1/10, zstd -7, 256 KiB", Case::Own(-7, KIB256, 10)),
        (
            "own, 3-D 1/10, zstd -3, 128 KiB",
            Case::Own(-3, 128 << 10, 10),
        ),
        (
            "own, 3-D 1/10, zstd -5, 128 KiB",
            Case::Own(-5, 128 << 10, 10),
        ),
        (
            "own, 3-D 1/10, zstd -3, 64 KiB",
            Case::Own(-3, 64 << 10, 10),
        ),
        ("csv, std::fmt", Case::CsvStd),
        ("csv, zmij", Case::CsvZmij),
    ]
}

fn main() {
    let mut args = std::env::args().skip(1);
    let runs: usize = args
        .next()
        .map_or(3, |a| a.parse().expect("RUNS: a number"));
    let secs: f64 = args
        .next()
        .map_or(30.0, |a| a.parse().expect("SECONDS: a number"));
    let only = args.next().unwrap_or_default();
    let o = Overrides {
        scenario: Some(Scenario::B),
        config_file: None,
        sets: vec![parse_set(&format!("duration_s={secs}")).expect("set")],
    };
    let cfg = config::load(&o).expect("config");
    let t0 = thread_cpu_s();
    let (rows, err) = quad_flight::run(&cfg);
    let flight_s = thread_cpu_s() - t0;
    assert!(err.is_none(), "the flight failed: {err:?}");
    let path_m = reference_path(&cfg);
    let dir = std::env::temp_dir().join(format!("log-backends-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("out");
    let cases = cases();
    let ticks = rows.len() as f64;
    println!(
        "{} ticks, best of {runs} runs; the flight itself (into memory): {:.2} us/tick",
        rows.len(),
        flight_s / rows.len() as f64 * 1e6
    );
    println!("| writer | CPU us/tick, calling thread | all threads | bytes/tick |");
    println!("|---|---:|---:|---:|");
    for (name, case) in cases.iter().filter(|(n, _)| n.contains(&only)) {
        let (mut best, mut best_all) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..runs {
            let (t0, p0) = (thread_cpu_s(), process_cpu_s());
            match case {
                Case::Sdk(level) => sdk(&rows, &file, *level),
                Case::Crate(level) => mcap_crate(&rows, &file, *level),
                Case::Own(level, chunk, scene) => {
                    own(&rows, &file, *level, &path_m, *chunk, *scene)
                }
                Case::CsvStd => csv_std(&rows, &file),
                Case::CsvZmij => csv_zmij(&rows, &file),
            }
            best = best.min(thread_cpu_s() - t0);
            best_all = best_all.min(process_cpu_s() - p0);
        }
        let bytes = std::fs::metadata(&file).map_or(0, |m| m.len()) as f64;
        println!(
            "| {name} | {:.2} | {:.2} | {:.0} |",
            best / ticks * 1e6,
            best_all / ticks * 1e6,
            bytes / ticks
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
