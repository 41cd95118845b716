//! Monte Carlo sweeps (`orchestrator sweep SPEC.toml --out DIR`) and the
//! merge of their shards (`orchestrator merge DIR... --out DIR`).
//!
//! * [`spec`]: the spec file, checked field by field (exit 2 naming the field);
//! * [`build`]: the build that wrote a result (crate version and binary's build id);
//! * [`draw`]: run `i`'s values from (base seed, `i`) alone, as `--set` text;
//! * [`run`]: the flights (rayon in process, or the pipeline), metrics only;
//! * [`shard`]: `--shard I/N` or the scheduler's array index;
//! * [`row`], [`table`]: the rows and `runs.parquet`;
//! * [`summary`]: `summary.md` (the figures are `quad_plot::sweep`);
//! * [`merge`]: checking and reading the shards of one sweep;
//! * [`parts`]: a shard in progress on disk (flushed every few seconds, resumed);
//! * [`status`]: which shards of a sweep folder are done, partial or missing;
//! * [`error`]: the errors, [`SweepError`] (with [`shard::ShardError`], [`table::TableError`], [`merge::MergeError`]).
//!
//! An unsharded sweep writes `DIR/{runs.parquet, sweep.json, summary.md,
//! plots/}`; shard `I` of `N` writes `DIR/shard-IIII-of-NNNN/{runs.parquet,
//! sweep.json}`, and `merge` turns the shards into exactly the files of the
//! unsharded sweep.

#![warn(missing_docs)]

pub mod build;
pub mod draw;
pub mod error;
pub mod merge;
pub mod parts;
pub mod row;
pub mod run;
pub mod shard;
pub mod spec;
pub mod status;
pub mod summary;
pub mod table;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use error::SweepError;
use row::RunRow;
use spec::{Spec, SpecError};

/// `DIR/sweep.json`: what produced a `runs.parquet`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepInfo {
    /// The spec's hash ([`Spec::hash`]): shards of two specs do not merge.
    pub spec_hash: String,
    /// The tool and its build ([`table::tool_version`]): shards of two
    /// builds do not merge.
    pub version: String,
    /// This shard's index, from 0.
    pub shard_index: u64,
    /// The number of shards of the sweep (1: a whole sweep).
    pub shard_count: u64,
    /// The spec as flown (TOML), so that `merge` can summarise without it.
    pub spec_toml: String,
    /// The sweep's id (`--sweep-id`), when given: `merge --sweep-id` takes
    /// only the shards that carry it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep_id: Option<String>,
}

/// Read a spec, with `runs` (the `--runs` option) applied; returns it and its TOML text.
pub fn read_spec(path: &Path, runs: Option<u64>) -> Result<(Spec, String), SpecError> {
    let text = std::fs::read_to_string(path).map_err(|err| SpecError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    let mut t: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| SpecError::Parse {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    if let Some(n) = runs {
        t.insert(
            "runs".into(),
            toml::Value::Integer(n.min(i64::MAX as u64) as i64),
        );
    }
    let toml_text = toml::to_string(&t).map_err(|e| SpecError::Parse {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    Ok((Spec::from_table(t)?, toml_text))
}

/// The folder a shard writes into: `out` for a whole sweep,
/// `out/shard-IIII-of-NNNN` for shard `I` of `N`.
pub fn shard_dir(out: &Path, sh: shard::Shard) -> PathBuf {
    if sh.count > 1 {
        out.join(format!("shard-{:04}-of-{:04}", sh.index, sh.count))
    } else {
        out.to_path_buf()
    }
}

/// What [`write_tables`] wrote.
#[derive(Debug, Clone)]
pub struct Written {
    /// `runs.parquet`.
    pub parquet: PathBuf,
    /// `sweep.json`.
    pub info: PathBuf,
    /// `summary.md` and its text, for a whole sweep (not for a shard).
    pub summary: Option<(PathBuf, String)>,
}

/// Write `runs.parquet`, then `sweep.json` (the mark of a finished shard),
/// each atomically, and for a whole sweep `summary.md`.
pub fn write_tables(
    dir: &Path,
    spec: &Spec,
    info: &SweepInfo,
    rows: &[RunRow],
) -> Result<Written, SweepError> {
    let parquet = dir.join("runs.parquet");
    let tmp = parts::tmp_beside(&parquet);
    table::write(&tmp, spec, rows)?;
    std::fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .and_then(|()| std::fs::rename(&tmp, &parquet))
        .map_err(SweepError::write(&parquet))?;
    let js = dir.join("sweep.json");
    let text = serde_json::to_string_pretty(info).map_err(SweepError::Json)?;
    parts::write_atomic(&js, (text + "\n").as_bytes()).map_err(SweepError::write(&js))?;
    let summary = if info.shard_count > 1 {
        None
    } else {
        let md = summary::markdown(spec, rows);
        let mdp = dir.join("summary.md");
        std::fs::write(&mdp, &md).map_err(SweepError::write(&mdp))?;
        Some((mdp, md))
    };
    Ok(Written {
        parquet,
        info: js,
        summary,
    })
}
