//! What a sweep or a merge can end with.

use std::path::PathBuf;

use crate::merge::MergeError;
use crate::parts::PartsError;
use crate::shard::ShardError;
use crate::spec::SpecError;
use crate::table::TableError;

/// Why a sweep or a merge stopped. [`SweepError::is_usage`] sorts them
/// into refused input and a failure at run time.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The spec refused, naming its field.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// `--shard` / `--shards` or the scheduler's variables refused.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// The shards given to `merge` are not the shards of one sweep.
    #[error(transparent)]
    Merge(#[from] MergeError),
    /// A shard's parts on disk: another sweep there, or parts that do not add up (refused), or I/O.
    #[error(transparent)]
    Parts(#[from] PartsError),
    /// Writing `runs.parquet` (the error names it).
    #[error(transparent)]
    Table(#[from] TableError),
    /// Writing one of the sweep's files.
    #[error("writing {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why it could not be written.
        #[source]
        source: std::io::Error,
    },
    /// `sweep.json` could not be encoded.
    #[error("sweep.json: {0}")]
    Json(#[source] serde_json::Error),
    /// The worker threads of the in-process flights could not be started.
    #[error("worker threads: {0}")]
    Fly(#[source] rayon::ThreadPoolBuildError),
}

impl SweepError {
    /// Refused input (spec, shard options, shards that do not belong together).
    pub fn is_usage(&self) -> bool {
        match self {
            SweepError::Spec(_) | SweepError::Shard(_) | SweepError::Merge(_) => true,
            SweepError::Parts(e) => e.is_usage(),
            _ => false,
        }
    }

    /// Wrap an I/O error of writing `path`.
    pub fn write(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> SweepError {
        let path = path.to_path_buf();
        move |source| SweepError::Write { path, source }
    }
}
