//! `merge`: the shard folders of one sweep, checked to belong together
//! (same spec hash, build and sweep id, each shard exactly once; a
//! sweep folder with a shard not done is refused, naming them), read back
//! and put in the order the unsharded sweep writes.

use std::path::{Path, PathBuf};

use crate::row::RunRow;
use crate::spec::{Spec, SpecError};
use crate::table::{self, TableError};
use crate::SweepInfo;

/// Why shards cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// A folder or file could not be read.
    #[error("merge: {}: {source}", path.display())]
    Read {
        /// The folder or file.
        path: PathBuf,
        /// Why it could not be read.
        #[source]
        source: std::io::Error,
    },
    /// A folder given is neither a shard nor a folder of shards.
    #[error("merge: {} has no sweep.json and no shard-* folder", .0.display())]
    NoShards(PathBuf),
    /// A shard's `sweep.json` is not what a sweep writes.
    #[error("merge: {}: {source}", path.display())]
    Info {
        /// The `sweep.json`.
        path: PathBuf,
        /// What the JSON parser said.
        #[source]
        source: serde_json::Error,
    },
    /// A shard's `runs.parquet` (the error names it).
    #[error("merge: {0}")]
    Table(#[from] TableError),
    /// Two shards of different specs or builds.
    #[error("merge: {} has {what} {this} but {} has {first}: shards of different sweeps", dir.display(), first_dir.display())]
    Mismatch {
        /// The shard that differs.
        dir: PathBuf,
        /// The first shard.
        first_dir: PathBuf,
        /// What differs (`spec hash`, `version`).
        what: &'static str,
        /// Its value in `dir`.
        this: String,
        /// Its value in `first_dir`.
        first: String,
    },
    /// A shard whose `runs.parquet` is not the one its `sweep.json` describes.
    #[error("merge: {}: runs.parquet and sweep.json disagree on the spec hash or version", .0.display())]
    Disagree(PathBuf),
    /// Shards of sweeps cut into different numbers of shards.
    #[error("merge: {} is a shard of {count} but {} of {first_count}", dir.display(), first_dir.display())]
    Count {
        /// The shard that differs.
        dir: PathBuf,
        /// Its number of shards.
        count: u64,
        /// The first shard.
        first_dir: PathBuf,
        /// The first shard's number of shards.
        first_count: u64,
    },
    /// A shard missing or given more than once.
    #[error(
        "merge: shard {index}/{count} given {times} times (need each of the {count} shards once)"
    )]
    Shard {
        /// The shard's index.
        index: u64,
        /// The number of shards.
        count: u64,
        /// How many times it was given.
        times: usize,
    },
    /// Some shards of the sweep folder are not done (a task failed, or runs still).
    #[error(
        "merge: a sweep of {count} shards, not done: {not_done} (see `orchestrator sweep-status`)"
    )]
    Incomplete {
        /// The number of shards.
        count: u64,
        /// The shards not done ([`crate::status::Status::not_done`]).
        not_done: String,
    },
    /// `--sweep-id` given, and a shard of another sweep.
    #[error("merge: {} has sweep id {theirs:?}, expected {ours:?}: a shard of another sweep", dir.display())]
    SweepId {
        /// The shard.
        dir: PathBuf,
        /// Its sweep id.
        theirs: Option<String>,
        /// The one asked for.
        ours: String,
    },
    /// The spec in the shards' `sweep.json` is refused.
    #[error("merge: spec in sweep.json: {0}")]
    Spec(#[source] SpecError),
    /// The spec in the shards' `sweep.json` does not hash to its `spec_hash`.
    #[error("merge: the spec in sweep.json does not match its hash (written by another version?)")]
    Hash,
}

/// The shards of one sweep, read back.
#[derive(Debug)]
pub struct Merged {
    /// The sweep's spec.
    pub spec: Spec,
    /// The merged sweep's `sweep.json` (shard 0 of 1).
    pub info: SweepInfo,
    /// Every row, in the order of the unsharded sweep.
    pub rows: Vec<RunRow>,
    /// The number of shards merged.
    pub shards: usize,
}

/// Find, check and read the shards named by `dirs` (shard folders, or
/// folders holding `shard-*` folders).
///
/// With `sweep_id`, every shard must carry that id (`sweep --sweep-id`).
pub fn merge(dirs: &[PathBuf], sweep_id: Option<&str>) -> Result<Merged, MergeError> {
    let found: Vec<(PathBuf, SweepInfo)> = shard_dirs(dirs)?
        .into_iter()
        .map(|d| read_info(&d).map(|i| (d, i)))
        .collect::<Result<_, _>>()?;
    if let Some(id) = sweep_id {
        if let Some((d, i)) = found
            .iter()
            .find(|(_, i)| i.sweep_id.as_deref() != Some(id))
        {
            return Err(MergeError::SweepId {
                dir: d.clone(),
                theirs: i.sweep_id.clone(),
                ours: id.to_string(),
            });
        }
    }
    check_shards(&found, dirs)?;
    let first = found[0].1.clone();
    let t: toml::Table = first.spec_toml.parse().map_err(|e: toml::de::Error| {
        MergeError::Spec(SpecError::Parse {
            path: found[0].0.join("sweep.json"),
            msg: e.to_string(),
        })
    })?;
    let spec = Spec::from_table(t).map_err(MergeError::Spec)?;
    if spec.hash() != first.spec_hash {
        return Err(MergeError::Hash);
    }
    let mut rows = Vec::new();
    for (d, _) in &found {
        rows.extend(table::read(&d.join("runs.parquet"), &spec)?);
    }
    crate::row::sort_rows(&spec, &mut rows);
    Ok(Merged {
        spec,
        info: SweepInfo {
            shard_index: 0,
            shard_count: 1,
            ..first
        },
        rows,
        shards: found.len(),
    })
}

/// The shard folders named by `dirs`: each folder with a `sweep.json`, or
/// its `shard-*` subfolders.
fn shard_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, MergeError> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join("sweep.json").is_file() {
            out.push(d.clone());
            continue;
        }
        let mut subs: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(|source| MergeError::Read {
                path: d.clone(),
                source,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.join("sweep.json").is_file()
                    && p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with("shard-"))
            })
            .collect();
        if subs.is_empty() {
            // Shards started but none done: name them.
            return Err(match crate::status::status(d) {
                Ok(st) if !st.complete() => MergeError::Incomplete {
                    count: st.count,
                    not_done: st.not_done(),
                },
                _ => MergeError::NoShards(d.clone()),
            });
        }
        subs.sort();
        out.append(&mut subs);
    }
    Ok(out)
}

fn read_info(dir: &Path) -> Result<SweepInfo, MergeError> {
    let path = dir.join("sweep.json");
    let text = std::fs::read_to_string(&path).map_err(|source| MergeError::Read {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| MergeError::Info { path, source })
}

/// Check that the shards are all the shards of one sweep, each once.
/// A shard not found is reported with every other one not found, each
/// `partial` when one of `dirs` holds it unfinished, else `missing`.
fn check_shards(found: &[(PathBuf, SweepInfo)], dirs: &[PathBuf]) -> Result<(), MergeError> {
    let (d0, first) = &found[0];
    for (d, i) in found {
        let id = |i: &SweepInfo| i.sweep_id.clone().unwrap_or_else(|| "(none)".into());
        for (what, a, b) in [
            ("spec hash", i.spec_hash.clone(), first.spec_hash.clone()),
            ("build", i.version.clone(), first.version.clone()),
            ("sweep id", id(i), id(first)),
        ] {
            if a != b {
                return Err(MergeError::Mismatch {
                    dir: d.clone(),
                    first_dir: d0.clone(),
                    what,
                    this: a,
                    first: b,
                });
            }
        }
        let meta = table::read_meta(&d.join("runs.parquet"))?;
        if meta.spec_hash.as_deref() != Some(&i.spec_hash)
            || meta.version.as_deref() != Some(&i.version)
        {
            return Err(MergeError::Disagree(d.clone()));
        }
        if i.shard_count != first.shard_count {
            return Err(MergeError::Count {
                dir: d.clone(),
                count: i.shard_count,
                first_dir: d0.clone(),
                first_count: first.shard_count,
            });
        }
    }
    let n = first.shard_count;
    let mut missing = Vec::new();
    for k in 0..n {
        let times = found.iter().filter(|(_, i)| i.shard_index == k).count();
        match times {
            1 => {}
            0 => missing.push(k),
            _ => {
                return Err(MergeError::Shard {
                    index: k,
                    count: n,
                    times,
                })
            }
        }
    }
    if missing.is_empty() {
        return Ok(());
    }
    let partial: Vec<u64> = dirs
        .iter()
        .filter_map(|d| crate::status::status(d).ok())
        .filter(|st| st.count == n)
        .flat_map(|st| st.shards)
        .filter(|(_, s)| matches!(s, crate::status::ShardState::Partial { .. }))
        .map(|(i, _)| i)
        .collect();
    let not_done: Vec<String> = missing
        .iter()
        .map(|k| {
            let how = if partial.contains(k) {
                "partial"
            } else {
                "missing"
            };
            format!("{k} ({how})")
        })
        .collect();
    Err(MergeError::Incomplete {
        count: n,
        not_done: not_done.join(", "),
    })
}
