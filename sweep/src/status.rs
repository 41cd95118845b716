//! `orchestrator sweep-status DIR`: which shards of a sweep folder are
//! done (`runs.parquet` and `sweep.json`), partial (`parts/`: the runs on
//! disk so far) or missing (no folder), read from the folder alone.

use std::path::{Path, PathBuf};

use crate::parts::{self, PartsError, PARTS, PARTS_INFO};
use crate::spec::{Spec, SpecError};
use crate::table;
use crate::SweepInfo;

/// Where one shard stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShardState {
    /// Finished: `runs.parquet` and `sweep.json`.
    Done,
    /// Started: `runs_done` of its `runs` runs are on disk (`runs` is
    /// `None` before the shard wrote its `parts/info.json`).
    Partial {
        /// Runs on disk.
        runs_done: u64,
        /// The shard's runs, once known.
        runs: Option<u64>,
    },
    /// No folder for it.
    Missing,
}

/// The shards of one sweep folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    /// The number of shards (from the folder names `shard-IIII-of-NNNN`).
    pub count: u64,
    /// Shard index and state, for every index below `count`.
    pub shards: Vec<(u64, ShardState)>,
}

impl Status {
    /// Whether every shard is done.
    pub fn complete(&self) -> bool {
        self.shards.iter().all(|(_, s)| *s == ShardState::Done)
    }

    /// `shard 3/4: partial (5 of 12 runs)`, one line a shard.
    pub fn lines(&self) -> Vec<String> {
        let n = self.count;
        self.shards
            .iter()
            .map(|(i, s)| match s {
                ShardState::Done => format!("shard {i}/{n}: done"),
                ShardState::Partial { runs_done, runs } => {
                    let of = runs.map_or("?".to_string(), |r| r.to_string());
                    format!("shard {i}/{n}: partial ({runs_done} of {of} runs on disk)")
                }
                ShardState::Missing => format!("shard {i}/{n}: missing"),
            })
            .collect()
    }

    /// The indices not done, e.g. `1, 3 (partial), 4 (missing)`.
    pub fn not_done(&self) -> String {
        let v: Vec<String> = self
            .shards
            .iter()
            .filter_map(|(i, s)| match s {
                ShardState::Done => None,
                ShardState::Partial { .. } => Some(format!("{i} (partial)")),
                ShardState::Missing => Some(format!("{i} (missing)")),
            })
            .collect();
        v.join(", ")
    }
}

/// Why the folder could not be read as a sweep.
#[derive(Debug, thiserror::Error)]
pub enum StatusError {
    /// The folder could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The folder.
        path: PathBuf,
        /// Why it could not be read.
        #[source]
        source: std::io::Error,
    },
    /// The folder holds no sweep.
    #[error("{}: no shard-IIII-of-NNNN folder and no sweep", .0.display())]
    NoSweep(PathBuf),
    /// Shards of sweeps cut into different numbers of shards.
    #[error("{}: shards of {a} and of {b} in one folder", dir.display())]
    Counts {
        /// The folder.
        dir: PathBuf,
        /// One number of shards.
        a: u64,
        /// Another.
        b: u64,
    },
    /// A shard's parts could not be read.
    #[error(transparent)]
    Parts(#[from] PartsError),
    /// The spec a shard's `parts/info.json` holds is not TOML.
    #[error("{}: spec: {source}", path.display())]
    SpecToml {
        /// The `info.json`.
        path: PathBuf,
        /// What the TOML parser said.
        #[source]
        source: toml::de::Error,
    },
    /// The spec a shard's `parts/info.json` holds is refused.
    #[error("{}: spec: {source}", path.display())]
    Spec {
        /// The `info.json`.
        path: PathBuf,
        /// Why the spec is refused.
        #[source]
        source: SpecError,
    },
}

/// `shard-IIII-of-NNNN` → (I, N).
fn parse_name(name: &str) -> Option<(u64, u64)> {
    let (i, n) = name.strip_prefix("shard-")?.split_once("-of-")?;
    Some((i.parse().ok()?, n.parse().ok()?))
}

/// The shards of sweep folder `dir` (the `--out` of its shards, or of a
/// whole sweep: then one shard).
pub fn status(dir: &Path) -> Result<Status, StatusError> {
    let read = |source| StatusError::Read {
        path: dir.to_path_buf(),
        source,
    };
    let mut found: Vec<(u64, u64, PathBuf)> = Vec::new();
    for e in std::fs::read_dir(dir).map_err(read)? {
        let p = e.map_err(read)?.path();
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        if let Some((i, n)) = name.as_deref().and_then(parse_name) {
            found.push((i, n, p));
        }
    }
    if found.is_empty() {
        if dir.join("sweep.json").is_file() || dir.join(PARTS).is_dir() {
            found.push((0, 1, dir.to_path_buf()));
        } else {
            return Err(StatusError::NoSweep(dir.to_path_buf()));
        }
    }
    let count = found[0].1;
    if let Some(&(_, b, _)) = found.iter().find(|f| f.1 != count) {
        return Err(StatusError::Counts {
            dir: dir.to_path_buf(),
            a: count,
            b,
        });
    }
    let mut shards = Vec::new();
    for i in 0..count {
        let state = match found.iter().find(|f| f.0 == i) {
            None => ShardState::Missing,
            Some((_, _, p)) => shard_state(p)?,
        };
        shards.push((i, state));
    }
    Ok(Status { count, shards })
}

/// Done, or partial with the runs of its parts.
fn shard_state(dir: &Path) -> Result<ShardState, StatusError> {
    let pdir = dir.join(PARTS);
    if !pdir.is_dir() {
        if dir.join("sweep.json").is_file() && dir.join("runs.parquet").is_file() {
            return Ok(ShardState::Done);
        }
        return Ok(ShardState::Partial {
            runs_done: 0,
            runs: None,
        });
    }
    let info_path = pdir.join(PARTS_INFO);
    if !info_path.is_file() {
        return Ok(ShardState::Partial {
            runs_done: 0,
            runs: None,
        });
    }
    let info: SweepInfo = parts::read_info(&info_path)?;
    let table = info
        .spec_toml
        .parse::<toml::Table>()
        .map_err(|source| StatusError::SpecToml {
            path: info_path.clone(),
            source,
        })?;
    let spec = Spec::from_table(table).map_err(|source| StatusError::Spec {
        path: info_path.clone(),
        source,
    })?;
    let per_run = (spec.scenarios.len() * spec.variants.len()).max(1) as u64;
    let mut rows = 0;
    let rd = std::fs::read_dir(&pdir).map_err(|source| StatusError::Read {
        path: pdir.clone(),
        source,
    })?;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("part-") && name.ends_with(".parquet") {
            rows += table::read_meta(&e.path()).map_err(PartsError::from)?.rows;
        }
    }
    let runs = (0..spec.runs)
        .filter(|r| r % info.shard_count == info.shard_index)
        .count() as u64;
    Ok(ShardState::Partial {
        runs_done: rows / per_run,
        runs: Some(runs),
    })
}
