//! `orchestrator merge DIR... --out DIR`: the shards of a sweep merged into
//! what one unsharded sweep writes (`quad_sweep::merge`), optionally after
//! waiting for them to be done.

use std::path::PathBuf;
use std::time::Duration;

use quad_sweep::SweepError;

use super::sweep::{positive_seconds, write_results};
use crate::error::CliError;

/// `orchestrator merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// Shard folders (each with sweep.json and runs.parquet), or folders holding `shard-*` folders.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "sweep")]
    pub out: PathBuf,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
    /// Merge only shards whose sweep.json carries this id (`sweep --sweep-id`).
    #[arg(long, value_name = "ID")]
    pub sweep_id: Option<String>,
    /// Merge only shards of this spec (its hash, with `--runs` as the shards were flown).
    #[arg(long, value_name = "SPEC")]
    pub spec: Option<PathBuf>,
    /// With --spec: the `--runs` the shards were flown with.
    #[arg(long, requires = "spec")]
    pub runs: Option<u64>,
    /// Wait at most this long for every shard to be done (`sweep-status`),
    /// then merge, or fail naming the shards not done.
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
    pub wait: Option<f64>,
}

/// `orchestrator merge DIR... --out DIR`: checks the shards and what the
/// figures need (the font) before it writes anything.
pub fn merge(a: &MergeArgs) -> Result<(), CliError> {
    if let Some(secs) = a.wait {
        wait_done(&a.dirs, Duration::from_secs_f64(secs));
    }
    let m = quad_sweep::merge::merge(&a.dirs, a.sweep_id.as_deref()).map_err(SweepError::from)?;
    if let Some(path) = &a.spec {
        let (spec, _) = quad_sweep::read_spec(path, a.runs)?;
        if spec.hash() != m.info.spec_hash {
            return Err(CliError::Usage(format!(
                "merge: the shards' spec hash is {}, but {}'s is {}: shards of another spec; nothing written",
                m.info.spec_hash,
                path.display(),
                spec.hash()
            )));
        }
    }
    if !a.no_plots {
        quad_plot::ensure_font().map_err(|e| {
            CliError::Usage(format!("{e} (or merge with --no-plots); nothing written"))
        })?;
    }
    std::fs::create_dir_all(&a.out).map_err(|source| CliError::Output {
        path: a.out.clone(),
        what: "cannot create folder",
        source,
    })?;
    eprintln!("merge: {} shards, {} rows", m.shards, m.rows.len());
    write_results(&a.out, &m.spec, &m.info, &m.rows, !a.no_plots)
}

/// Wait until every folder of `dirs` is a sweep folder whose shards are
/// all done, or `limit` has passed (then `merge` names those not done).
/// Prints the shards not done every minute.
fn wait_done(dirs: &[PathBuf], limit: Duration) {
    const POLL: Duration = Duration::from_secs(2);
    const REPORT: Duration = Duration::from_secs(60);
    let start = std::time::Instant::now();
    let mut reported = start;
    loop {
        let pending: Vec<String> = dirs
            .iter()
            .filter_map(|d| match quad_sweep::status::status(d) {
                Ok(st) if st.complete() => None,
                Ok(st) => Some(format!("{}: not done: {}", d.display(), st.not_done())),
                Err(e) => Some(e.to_string()),
            })
            .collect();
        if pending.is_empty() || start.elapsed() >= limit {
            return;
        }
        if reported.elapsed() >= REPORT {
            reported = std::time::Instant::now();
            eprintln!(
                "merge: waiting ({:.0} of {:.0} s): {}",
                start.elapsed().as_secs_f64(),
                limit.as_secs_f64(),
                pending.join("; ")
            );
        }
        std::thread::sleep(POLL.min(limit.saturating_sub(start.elapsed())));
    }
}
