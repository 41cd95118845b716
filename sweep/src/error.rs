//! What a sweep or a merge can end with.

use std::path::PathBuf;

use crate::merge::MergeError;
use crate::spec::SpecError;

/// Why a sweep or a merge stopped. [`SweepError::is_usage`] sorts them
/// into refused input and a failure at run time.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The spec refused, naming its field.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// `--shard` / `--shards` or the scheduler's variables refused.
    #[error("{0}")]
    Shard(String),
    /// The shards given to `merge` are not the shards of one sweep.
    #[error(transparent)]
    Merge(#[from] MergeError),
    #[error("writing {}: {msg}", path.display())]
    Table { path: PathBuf, msg: String },
    #[error("writing {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("sweep.json: {0}")]
    Json(#[source] serde_json::Error),
    /// The flights could not be flown (the worker pool, or the pipeline's set-up).
    #[error("{0}")]
    Fly(String),
}

impl SweepError {
    /// Refused input (spec, shard options, shards that do not belong together).
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            SweepError::Spec(_) | SweepError::Shard(_) | SweepError::Merge(_)
        )
    }

    /// Wrap an I/O error of writing `path`.
    pub fn write(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> SweepError {
        let path = path.to_path_buf();
        move |source| SweepError::Write { path, source }
    }
}
