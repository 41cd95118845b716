//! `orchestrator sweep-status DIR`: which shards of a sweep folder are
//! done, partial or missing (`quad_sweep::status`).

use std::path::PathBuf;

use crate::error::CliError;
use crate::say;

/// `orchestrator sweep-status`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepStatusArgs {
    /// A sweep's --out folder (its shard-* folders).
    pub dir: PathBuf,
}

/// `orchestrator sweep-status DIR`: one line per shard (done, partial with
/// its runs on disk, missing); exit 0 when every shard is done, 1 otherwise.
pub fn sweep_status(a: &SweepStatusArgs) -> Result<(), CliError> {
    let st = quad_sweep::status::status(&a.dir).map_err(|e| CliError::Usage(e.to_string()))?;
    for l in st.lines() {
        say!("{l}");
    }
    if st.complete() {
        say!(
            "all {} shards done: `orchestrator merge {}` merges them",
            st.count,
            a.dir.display()
        );
        Ok(())
    } else {
        Err(CliError::Failed(format!(
            "{}: not done: {}",
            a.dir.display(),
            st.not_done()
        )))
    }
}
