//! `runs.parquet`: one row per (run, scenario, controller), written and read
//! with the `parquet` crate's Arrow API.
//!
//! Features chosen: `default-features = false, features = ["arrow", "snap"]`.
//! The defaults bring every codec, and zstd, lz4 and brotli are C libraries
//! built by `cc` (plus flate2); `arrow` gives the `RecordBatch` writer and
//! reader used here; `snap` is Snappy in pure Rust, the codec pandas and
//! pyarrow read everywhere. The file is one row group written in one go,
//! so the same rows always give the same bytes (`merge` relies on it).
//!
//! Columns: `run` (u64), `scenario`, `controller_name` (the spec's name of
//! the controller), `controller`, `observer` (strings, as `metrics.json`
//! names them), `seed` (u64), one column per drawn
//! parameter (f64, or the `--set` text of a non-numeric choice), `failed`,
//! `fail_tick`, `fail_time_s`, `fail_reason`, the metrics of
//! [`super::row::metric_names`] (f64, null where undefined), `success`,
//! `replay`. Key-value metadata: `quadpipe.spec_hash`, `quadpipe.version`.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{ArrowError, DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::errors::ParquetError;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use crate::draw::value_text;
use crate::row::{metric_names, RunRow};
use crate::spec::Spec;

/// Metadata key of the spec hash.
pub const META_SPEC_HASH: &str = "quadpipe.spec_hash";
/// Metadata key of the tool version and build ([`tool_version`]).
pub const META_VERSION: &str = "quadpipe.version";

/// Why `runs.parquet` could not be written or read; every variant names
/// the file (`op` is `writing` or `reading`).
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// Opening or creating the file.
    #[error("{op} {}: {source}", path.display())]
    Io {
        /// `writing` or `reading`.
        op: &'static str,
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// The Parquet writer or reader.
    #[error("{op} {}: {source}", path.display())]
    Parquet {
        /// `writing` or `reading`.
        op: &'static str,
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: ParquetError,
    },
    /// The Arrow batch of the rows.
    #[error("{op} {}: {source}", path.display())]
    Arrow {
        /// `writing` or `reading`.
        op: &'static str,
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: ArrowError,
    },
    /// A column missing, or of another type.
    #[error("reading {}: column `{name}` missing or of another type", path.display())]
    Column {
        /// The file.
        path: PathBuf,
        /// The column.
        name: String,
    },
    /// A `scenario` cell that is not A, B or C (`reason` is the scenario's own message).
    #[error("reading {}: column `scenario`: {reason}", path.display())]
    Scenario {
        /// The file.
        path: PathBuf,
        /// What the scenario's parser said.
        reason: String,
    },
}

const WRITING: &str = "writing";
const READING: &str = "reading";

impl TableError {
    fn io(op: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> TableError {
        let path = path.to_path_buf();
        move |source| TableError::Io { op, path, source }
    }

    fn parquet(op: &'static str, path: &Path) -> impl FnOnce(ParquetError) -> TableError {
        let path = path.to_path_buf();
        move |source| TableError::Parquet { op, path, source }
    }

    fn arrow(op: &'static str, path: &Path) -> impl FnOnce(ArrowError) -> TableError {
        let path = path.to_path_buf();
        move |source| TableError::Arrow { op, path, source }
    }
}

pub use crate::build::tool_version;

fn schema(spec: &Spec) -> Schema {
    let mut f = vec![
        Field::new("run", DataType::UInt64, false),
        Field::new("scenario", DataType::Utf8, false),
        Field::new("controller_name", DataType::Utf8, false),
        Field::new("controller", DataType::Utf8, false),
        Field::new("observer", DataType::Utf8, false),
        Field::new("seed", DataType::UInt64, false),
    ];
    for p in &spec.params {
        let t = if p.is_numeric() {
            DataType::Float64
        } else {
            DataType::Utf8
        };
        f.push(Field::new(&p.name, t, false));
    }
    f.push(Field::new("failed", DataType::Boolean, false));
    f.push(Field::new("fail_tick", DataType::UInt64, true));
    f.push(Field::new("fail_time_s", DataType::Float64, true));
    f.push(Field::new("fail_reason", DataType::Utf8, true));
    for m in metric_names() {
        f.push(Field::new(m, DataType::Float64, true));
    }
    f.push(Field::new("success", DataType::Boolean, false));
    f.push(Field::new("replay", DataType::Utf8, false));
    Schema::new(f)
}

fn as_f64(v: &toml::Value) -> f64 {
    match v {
        toml::Value::Float(x) => *x,
        toml::Value::Integer(i) => *i as f64,
        _ => f64::NAN,
    }
}

fn batch(spec: &Spec, rows: &[RunRow]) -> Result<RecordBatch, ArrowError> {
    let strs = |f: &dyn Fn(&RunRow) -> String| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let mut cols: Vec<ArrayRef> = vec![
        Arc::new(UInt64Array::from(
            rows.iter().map(|r| r.run).collect::<Vec<_>>(),
        )),
        strs(&|r| r.scenario.name().to_string()),
        strs(&|r| r.controller_name.clone()),
        strs(&|r| r.controller.clone()),
        strs(&|r| r.observer.clone()),
        Arc::new(UInt64Array::from(
            rows.iter().map(|r| r.seed).collect::<Vec<_>>(),
        )),
    ];
    for (i, p) in spec.params.iter().enumerate() {
        if p.is_numeric() {
            let v: Vec<f64> = rows.iter().map(|r| as_f64(&r.params[i])).collect();
            cols.push(Arc::new(Float64Array::from(v)));
        } else {
            cols.push(strs(&|r| value_text(&r.params[i])));
        }
    }
    cols.push(Arc::new(BooleanArray::from(
        rows.iter().map(|r| r.failed).collect::<Vec<_>>(),
    )));
    cols.push(Arc::new(UInt64Array::from(
        rows.iter().map(|r| r.fail_tick).collect::<Vec<_>>(),
    )));
    cols.push(Arc::new(Float64Array::from(
        rows.iter().map(|r| r.fail_time_s).collect::<Vec<_>>(),
    )));
    cols.push(Arc::new(StringArray::from(
        rows.iter()
            .map(|r| r.fail_reason.clone())
            .collect::<Vec<_>>(),
    )));
    for m in 0..metric_names().len() {
        cols.push(Arc::new(Float64Array::from(
            rows.iter().map(|r| r.metrics[m]).collect::<Vec<_>>(),
        )));
    }
    cols.push(Arc::new(BooleanArray::from(
        rows.iter().map(|r| r.success).collect::<Vec<_>>(),
    )));
    cols.push(strs(&|r| r.replay.clone()));
    RecordBatch::try_new(Arc::new(schema(spec)), cols)
}

/// Write `rows` to `path` (one row group, Snappy).
pub fn write(path: &Path, spec: &Spec, rows: &[RunRow]) -> Result<(), TableError> {
    let b = batch(spec, rows).map_err(TableError::arrow(WRITING, path))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_max_row_group_size(rows.len().max(1))
        .set_key_value_metadata(Some(vec![
            KeyValue::new(META_SPEC_HASH.into(), spec.hash()),
            KeyValue::new(META_VERSION.into(), tool_version()),
        ]))
        .build();
    let file = File::create(path).map_err(TableError::io(WRITING, path))?;
    let failed = TableError::parquet(WRITING, path);
    ArrowWriter::try_new(file, b.schema(), Some(props))
        .and_then(|mut w| {
            w.write(&b)?;
            w.close()
        })
        .map_err(failed)?;
    Ok(())
}

/// What a `runs.parquet` says about itself.
#[derive(Debug, Clone, PartialEq)]
pub struct FileMeta {
    /// Its [`META_SPEC_HASH`].
    pub spec_hash: Option<String>,
    /// Its [`META_VERSION`].
    pub version: Option<String>,
    /// Rows in the file.
    pub rows: u64,
}

/// The metadata of `path`.
pub fn read_meta(path: &Path) -> Result<FileMeta, TableError> {
    let file = File::open(path).map_err(TableError::io(READING, path))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(TableError::parquet(READING, path))?;
    let kv = b.metadata().file_metadata().key_value_metadata();
    let get = |k: &str| {
        kv.and_then(|kv| kv.iter().find(|e| e.key == k))
            .and_then(|e| e.value.clone())
    };
    Ok(FileMeta {
        spec_hash: get(META_SPEC_HASH),
        version: get(META_VERSION),
        rows: b.metadata().file_metadata().num_rows().max(0) as u64,
    })
}

fn column<'a, T: 'static>(
    b: &'a RecordBatch,
    path: &Path,
    name: &str,
) -> Result<&'a T, TableError> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| TableError::Column {
            path: path.to_path_buf(),
            name: name.to_string(),
        })
}

fn opt<T>(a: &dyn Array, i: usize, v: T) -> Option<T> {
    (!a.is_null(i)).then_some(v)
}

/// Read the rows of `path`, written for `spec`.
pub fn read(path: &Path, spec: &Spec) -> Result<Vec<RunRow>, TableError> {
    let file = File::open(path).map_err(TableError::io(READING, path))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(TableError::parquet(READING, path))?;
    let mut rows = Vec::new();
    for b in reader {
        let b = b.map_err(TableError::arrow(READING, path))?;
        rows.extend(rows_of(&b, path, spec)?);
    }
    Ok(rows)
}

fn rows_of(b: &RecordBatch, path: &Path, spec: &Spec) -> Result<Vec<RunRow>, TableError> {
    let run = column::<UInt64Array>(b, path, "run")?;
    let s = |n| column::<StringArray>(b, path, n);
    let (scen, name) = (s("scenario")?, s("controller_name")?);
    let (ctrl, obs) = (s("controller")?, s("observer")?);
    let seed = column::<UInt64Array>(b, path, "seed")?;
    let failed = column::<BooleanArray>(b, path, "failed")?;
    let ft = column::<UInt64Array>(b, path, "fail_tick")?;
    let fs = column::<Float64Array>(b, path, "fail_time_s")?;
    let fr = s("fail_reason")?;
    let success = column::<BooleanArray>(b, path, "success")?;
    let replay = s("replay")?;
    let metrics: Vec<&Float64Array> = metric_names()
        .iter()
        .map(|m| column::<Float64Array>(b, path, m))
        .collect::<Result<_, _>>()?;
    let mut out = Vec::with_capacity(b.num_rows());
    for i in 0..b.num_rows() {
        let mut params = Vec::with_capacity(spec.params.len());
        for p in &spec.params {
            params.push(if p.is_numeric() {
                toml::Value::Float(column::<Float64Array>(b, path, &p.name)?.value(i))
            } else {
                let text = s(&p.name)?.value(i);
                p.extremes()
                    .into_iter()
                    .find(|v| value_text(v) == text)
                    .unwrap_or_else(|| toml::Value::String(text.to_string()))
            });
        }
        out.push(RunRow {
            run: run.value(i),
            scenario: scen
                .value(i)
                .parse()
                .map_err(|reason| TableError::Scenario {
                    path: path.to_path_buf(),
                    reason,
                })?,
            controller_name: name.value(i).to_string(),
            controller: ctrl.value(i).to_string(),
            observer: obs.value(i).to_string(),
            seed: seed.value(i),
            params,
            failed: failed.value(i),
            fail_tick: opt(ft, i, ft.value(i)),
            fail_time_s: opt(fs, i, fs.value(i)),
            fail_reason: opt(fr, i, fr.value(i).to_string()),
            metrics: metrics.iter().map(|m| opt(*m, i, m.value(i))).collect(),
            success: success.value(i),
            replay: replay.value(i).to_string(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_errors_name_the_file_and_keep_their_source() {
        let dir = std::env::temp_dir().join(format!("table-errs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let missing = dir.join("missing.parquet");
        match read_meta(&missing) {
            Err(e @ TableError::Io { .. }) => {
                assert_eq!(
                    e.to_string(),
                    format!(
                        "reading {}: {}",
                        missing.display(),
                        std::error::Error::source(&e).expect("io source")
                    )
                );
            }
            other => panic!("expected an I/O error, got {other:?}"),
        }
        let bogus = dir.join("runs.parquet");
        std::fs::write(&bogus, "not a parquet file").expect("write");
        match read_meta(&bogus) {
            Err(TableError::Parquet { op, path, source }) => {
                assert_eq!((op, path), (READING, bogus.clone()));
                assert!(!source.to_string().is_empty());
            }
            other => panic!("expected a parquet error, got {other:?}"),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
