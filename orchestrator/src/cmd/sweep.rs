//! `orchestrator sweep SPEC --out DIR` and `orchestrator merge DIR... --out DIR`:
//! the command-line side of `quad_sweep` (its options, the progress bar,
//! what is printed, the figures of `quad_plot::sweep`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use quad_sweep::row::RunRow;
use quad_sweep::spec::Spec;
use quad_sweep::{draw, run, shard, SweepInfo};

use crate::error::CliError;
use crate::progress::Progress;
use crate::say;

/// `orchestrator sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The sweep spec (TOML; see sweeps/robustness.toml).
    pub spec: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "sweep")]
    pub out: PathBuf,
    /// Fly only the runs with `index % N == I` (wins over the scheduler's variables).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Number of shards, for schedulers whose index variable comes without a count
    /// (Kubernetes JOB_COMPLETION_INDEX, HQ_TASK_ID).
    #[arg(long, value_name = "N")]
    pub shards: Option<u64>,
    /// Override the spec's number of runs.
    #[arg(long)]
    pub runs: Option<u64>,
    /// Worker threads for in-process flights (default: one per core).
    #[arg(long, value_parser = worker_threads)]
    pub jobs: Option<usize>,
    /// Fly every run through the multi-process pipeline (one at a time).
    #[arg(long)]
    pub pipeline: bool,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
}

/// `--jobs N`: a number of worker threads, at least one.
fn worker_threads(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1 (worker threads)".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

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
}

/// `orchestrator sweep SPEC --out DIR`.
pub fn sweep(a: &SweepArgs) -> Result<(), CliError> {
    let (spec, spec_toml) = quad_sweep::read_spec(&a.spec, a.runs)?;
    let env: HashMap<String, String> = std::env::vars().collect();
    let sh =
        shard::resolve(a.shard.as_deref(), a.shards, &env).map_err(quad_sweep::SweepError::from)?;
    eprintln!(
        "sweep: shard {}/{} from {}",
        sh.index,
        sh.count,
        sh.source.describe()
    );
    let plan = run::Plan::new(spec)?;
    let cmds = if a.pipeline {
        let cfg = plan
            .config(0, 0, &draw::draw(&plan.spec, 0))
            .map_err(|e| CliError::Usage(e.to_string()))?;
        quad_pipeline::check_placement(&cfg)?;
        Some(quad_pipeline::stage_commands(&cfg)?)
    } else {
        None
    };
    let dir = quad_sweep::shard_dir(&a.out, sh);
    std::fs::create_dir_all(&dir).map_err(|source| CliError::Output {
        path: dir.clone(),
        what: "cannot create folder",
        source,
    })?;
    let plots = !a.no_plots && sh.count == 1;
    if plots {
        quad_plot::ensure_font().map_err(|e| CliError::Usage(e.to_string()))?;
    }
    let mode = match &cmds {
        Some(c) => run::Mode::Pipeline(c),
        None => run::Mode::InProcess { threads: a.jobs },
    };
    let started = std::time::Instant::now();
    let bar = Progress::with_rate(run::flights(&plan, sh), "sweep");
    let rows = run::fly(&plan, sh, &mode, &|done| bar.set(done))?;
    bar.finish();
    let secs = started.elapsed().as_secs_f64();
    let threads = match mode {
        run::Mode::InProcess { threads } => threads.unwrap_or_else(rayon::current_num_threads),
        run::Mode::Pipeline(_) => 1,
    };
    say!(
        "{} flights in {secs:.2} s: {:.1} flights/s ({threads} worker threads, {})",
        rows.len(),
        rows.len() as f64 / secs.max(1e-9),
        if a.pipeline {
            "pipeline"
        } else {
            "in process, metrics only"
        }
    );
    let info = SweepInfo {
        spec_hash: plan.spec.hash(),
        version: quad_sweep::table::tool_version(),
        shard_index: sh.index,
        shard_count: sh.count,
        spec_toml,
    };
    write_results(&dir, &plan.spec, &info, &rows, plots)
}

/// Write the tables (and for a whole sweep `summary.md`, printed), then the figures if `plots`.
fn write_results(
    dir: &Path,
    spec: &Spec,
    info: &SweepInfo,
    rows: &[RunRow],
    plots: bool,
) -> Result<(), CliError> {
    let w = quad_sweep::write_tables(dir, spec, info, rows)?;
    say!(
        "wrote {} ({} rows) and {}",
        w.parquet.display(),
        rows.len(),
        w.info.display()
    );
    let Some((mdp, md)) = w.summary else {
        return Ok(());
    };
    say!("{md}");
    say!("wrote {}", mdp.display());
    if plots {
        let files = quad_plot::sweep::write(&dir.join("plots"), spec, rows)?;
        say!(
            "wrote {} plots to {}",
            files.len(),
            dir.join("plots").display()
        );
    }
    Ok(())
}

/// `orchestrator merge DIR... --out DIR`.
pub fn merge(a: &MergeArgs) -> Result<(), CliError> {
    let m = quad_sweep::merge::merge(&a.dirs).map_err(quad_sweep::SweepError::from)?;
    std::fs::create_dir_all(&a.out).map_err(|source| CliError::Output {
        path: a.out.clone(),
        what: "cannot create folder",
        source,
    })?;
    eprintln!("merge: {} shards, {} rows", m.shards, m.rows.len());
    write_results(&a.out, &m.spec, &m.info, &m.rows, !a.no_plots)
}
