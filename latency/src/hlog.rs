//! `latency.hlog`: the run's intervals (a second each, or a twentieth of a
//! shorter flight's ticks) as an HdrHistogram interval
//! log (V2 deflate), readable by the standard HdrHistogram tools.

use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use base64::Engine as _;
use hdrhistogram::serialization::interval_log::{
    IntervalLogIterator, IntervalLogWriterBuilder, LogEntry, LogIteratorError, Tag,
};
use hdrhistogram::serialization::{Deserializer, V2DeflateSerializer};
use hdrhistogram::Histogram;

use super::Recorder;

/// An interval log that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum HlogError {
    /// The log cannot be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The log.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// An interval's histogram is not base64.
    #[error("{}: bad base64 in an interval: {source}", path.display())]
    Base64 {
        /// The log.
        path: PathBuf,
        /// base64's error.
        #[source]
        source: base64::DecodeError,
    },
    /// An interval's histogram does not decode.
    #[error("{}: bad histogram: {source}", path.display())]
    Histogram {
        /// The log.
        path: PathBuf,
        /// hdrhistogram's error.
        #[source]
        source: hdrhistogram::serialization::DeserializeError,
    },
    /// A line of the interval log that does not parse (`offset` in bytes).
    #[error("{}: bad interval log at byte {offset}", path.display())]
    IntervalLog {
        /// The log.
        path: PathBuf,
        /// Where the bad line starts \[bytes\].
        offset: usize,
    },
}

/// One interval of an interval log.
#[derive(Debug, Clone)]
pub struct LoggedInterval {
    /// Its histogram, by [`crate::Metric::name`].
    pub tag: String,
    /// Start relative to the log's base time \[s\].
    pub start_s: f64,
    /// The interval's values \[ns\].
    pub hist: Histogram<u64>,
}

/// Hand every interval of an HdrHistogram V2 interval log to `visit`, one
/// at a time (one histogram in memory, whatever the run's length), read
/// with the hdrhistogram crate's own log iterator and deserializer.
pub fn for_each_interval(
    path: &Path,
    visit: &mut dyn FnMut(LoggedInterval),
) -> Result<(), HlogError> {
    let bytes = std::fs::read(path).map_err(|source| HlogError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut de = Deserializer::new();
    for entry in IntervalLogIterator::new(&bytes) {
        let i = match entry {
            Ok(LogEntry::Interval(i)) => i,
            Ok(_) => continue,
            Err(LogIteratorError::ParseError { offset }) => {
                return Err(HlogError::IntervalLog {
                    path: path.to_path_buf(),
                    offset,
                })
            }
        };
        let raw = base64::engine::general_purpose::STANDARD
            .decode(i.encoded_histogram())
            .map_err(|source| HlogError::Base64 {
                path: path.to_path_buf(),
                source,
            })?;
        let hist: Histogram<u64> =
            de.deserialize(&mut &raw[..])
                .map_err(|source| HlogError::Histogram {
                    path: path.to_path_buf(),
                    source,
                })?;
        visit(LoggedInterval {
            tag: i
                .tag()
                .map(|t| t.as_str().to_string())
                .unwrap_or_else(|| "untagged".into()),
            start_s: i.start_timestamp().as_secs_f64(),
            hist,
        });
    }
    Ok(())
}

impl Recorder {
    /// Write the interval log.
    pub fn write_hlog(&self, path: &Path, start: SystemTime) -> io::Result<()> {
        let mut f = io::BufWriter::new(std::fs::File::create(path)?);
        let mut ser = V2DeflateSerializer::new();
        let mut w = IntervalLogWriterBuilder::new()
            .add_comment("quadpipe latency log: values in ns, one interval per second per tag (or per 1/20 of a shorter flight's ticks)")
            .with_start_time(start)
            .with_base_time(start)
            .with_max_value_divisor(1.0)
            .begin_log_with(&mut f, &mut ser)?;
        let mut de = Deserializer::new();
        for i in &self.intervals {
            let hist: Histogram<u64> = de
                .deserialize(&mut i.encoded.as_slice())
                .map_err(|e| io::Error::other(format!("interval histogram: {e:?}")))?;
            w.write_histogram(
                &hist,
                Duration::from_nanos(i.start_ns),
                Duration::from_nanos(i.duration_ns),
                Tag::new(i.metric.name()),
            )
            .map_err(|e| io::Error::other(format!("{e:?}")))?;
        }
        drop(w);
        f.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Metric;

    #[test]
    fn summaries_and_interval_log() {
        let mut r = Recorder::new(0);
        for i in 1..=1000u64 {
            r.record(Metric::EndToEnd, i * 1000);
            r.tick(i * 2_000_000); // 2 s in total: two intervals
        }
        r.finish(2_000_000_001);
        let s = r.summaries();
        assert_eq!(s.len(), 1);
        let e = s[0].1;
        assert_eq!(e.count, 1000);
        assert!(
            (e.p50_ns as f64 - 500_000.0).abs() < 1000.0,
            "p50 {}",
            e.p50_ns
        );
        let dir = std::env::temp_dir().join(format!("hlog-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("l.hlog");
        r.write_hlog(&p, SystemTime::UNIX_EPOCH).expect("write");
        let text = std::fs::read(&p).expect("read");
        let n = hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&text)
            .filter_map(|e| match e {
                Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(i)) => {
                    Some(i.tag().map(|t| t.as_str().to_string()))
                }
                _ => None,
            })
            .count();
        assert!(n >= 2, "at least two intervals, got {n}");
        let _ = std::fs::remove_dir_all(dir);
    }
}
