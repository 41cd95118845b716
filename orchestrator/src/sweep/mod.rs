//! Monte Carlo sweeps (`orchestrator sweep SPEC.toml --out DIR`) and the
//! merge of their shards (`orchestrator merge DIR... --out DIR`).
//!
//! * [`spec`]: the spec file, its fields checked against one table (exit 2 naming the field);
//! * [`draw`]: run `i`'s values from (base seed, `i`) alone, as `--set` text;
//! * [`run`]: the flights (rayon in process, or the pipeline), metrics only;
//! * [`shard`]: `--shard I/N` or the scheduler's array index;
//! * [`row`], [`table`]: the rows and `runs.parquet`;
//! * [`summary`], [`plots`]: `summary.md` and the figures.
//!
//! An unsharded sweep writes `DIR/{runs.parquet, sweep.json, summary.md,
//! plots/}`; shard `I` of `N` writes `DIR/shard-IIII-of-NNNN/{runs.parquet,
//! sweep.json}`, and `merge` turns the shards into exactly the files of the
//! unsharded sweep.

pub mod draw;
pub mod plots;
pub mod row;
pub mod run;
pub mod shard;
pub mod spec;
pub mod summary;
pub mod table;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::CliError;
use crate::say;
use row::RunRow;
use spec::Spec;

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
    /// Worker threads for in-process flights, at least 1 (default: one per core).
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

/// `DIR/sweep.json`: what produced a `runs.parquet`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepInfo {
    pub spec_hash: String,
    pub version: String,
    pub shard_index: u64,
    pub shard_count: u64,
    /// The spec as flown (TOML), so that `merge` can summarise without it.
    pub spec_toml: String,
}

fn usage(e: impl std::fmt::Display) -> CliError {
    CliError::Usage(e.to_string())
}

/// Read a spec, with `--runs` applied; returns it and its TOML text.
fn read_spec(path: &Path, runs: Option<u64>) -> Result<(Spec, String), CliError> {
    let text = std::fs::read_to_string(path).map_err(|err| spec::SpecError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    let mut t: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| spec::SpecError::Parse {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    if let Some(n) = runs {
        t.insert(
            "runs".into(),
            toml::Value::Integer(n.min(i64::MAX as u64) as i64),
        );
    }
    let toml_text = toml::to_string(&t).map_err(usage)?;
    Ok((Spec::from_table(t)?, toml_text))
}

/// `orchestrator sweep SPEC --out DIR`.
pub fn cli(a: &SweepArgs) -> Result<(), CliError> {
    let (spec, spec_toml) = read_spec(&a.spec, a.runs)?;
    let env: HashMap<String, String> = std::env::vars().collect();
    let sh = shard::resolve(a.shard.as_deref(), a.shards, &env).map_err(usage)?;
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
        crate::pipeline::check_placement(&cfg)?;
        Some(crate::pipeline::stage_commands(&cfg)?)
    } else {
        None
    };
    let dir = if sh.count > 1 {
        a.out
            .join(format!("shard-{:04}-of-{:04}", sh.index, sh.count))
    } else {
        a.out.clone()
    };
    std::fs::create_dir_all(&dir).map_err(|source| CliError::Output {
        path: dir.clone(),
        what: "cannot create folder",
        source,
    })?;
    if !a.no_plots && sh.count == 1 {
        crate::plot::ensure_font().map_err(usage)?;
    }
    let mode = match &cmds {
        Some(c) => run::Mode::Pipeline(c),
        None => run::Mode::InProcess { threads: a.jobs },
    };
    let started = std::time::Instant::now();
    let rows = run::fly(&plan, sh, &mode).map_err(CliError::Failed)?;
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
        version: table::tool_version(),
        shard_index: sh.index,
        shard_count: sh.count,
        spec_toml,
    };
    write_results(&dir, &plan.spec, &info, &rows, sh.count == 1 && !a.no_plots)
}

/// Write `runs.parquet` and `sweep.json`, and for a whole sweep `summary.md`
/// and (if `plots`) the figures.
fn write_results(
    dir: &Path,
    spec: &Spec,
    info: &SweepInfo,
    rows: &[RunRow],
    plots: bool,
) -> Result<(), CliError> {
    let pq = dir.join("runs.parquet");
    table::write(&pq, spec, rows)
        .map_err(|e| CliError::Failed(format!("writing {}: {e}", pq.display())))?;
    let js = dir.join("sweep.json");
    let text = serde_json::to_string_pretty(info).map_err(|e| CliError::Failed(e.to_string()))?;
    std::fs::write(&js, text + "\n").map_err(CliError::write(&js))?;
    say!(
        "wrote {} ({} rows) and {}",
        pq.display(),
        rows.len(),
        js.display()
    );
    if info.shard_count > 1 {
        return Ok(());
    }
    let md = summary::markdown(spec, rows);
    let mdp = dir.join("summary.md");
    std::fs::write(&mdp, &md).map_err(CliError::write(&mdp))?;
    say!("{md}");
    say!("wrote {}", mdp.display());
    if plots {
        let files = plots::write(&dir.join("plots"), spec, rows)?;
        say!(
            "wrote {} plots to {}",
            files.len(),
            dir.join("plots").display()
        );
    }
    Ok(())
}

/// The shard folders named by `dirs`: each folder with a `sweep.json`, or
/// its `shard-*` subfolders.
fn shard_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, CliError> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join("sweep.json").is_file() {
            out.push(d.clone());
            continue;
        }
        let mut subs: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(|e| usage(format!("merge: {}: {e}", d.display())))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.join("sweep.json").is_file()
                    && p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with("shard-"))
            })
            .collect();
        if subs.is_empty() {
            return Err(usage(format!(
                "merge: {} has no sweep.json and no shard-* folder",
                d.display()
            )));
        }
        subs.sort();
        out.append(&mut subs);
    }
    Ok(out)
}

fn read_info(dir: &Path) -> Result<SweepInfo, CliError> {
    let p = dir.join("sweep.json");
    let text =
        std::fs::read_to_string(&p).map_err(|e| usage(format!("merge: {}: {e}", p.display())))?;
    serde_json::from_str(&text).map_err(|e| usage(format!("merge: {}: {e}", p.display())))
}

/// Check that the shards are all the shards of one sweep, each once.
fn check_shards(found: &[(PathBuf, SweepInfo)]) -> Result<(), CliError> {
    let (d0, first) = &found[0];
    for (d, i) in found {
        for (what, a, b) in [
            ("spec hash", &i.spec_hash, &first.spec_hash),
            ("tool version", &i.version, &first.version),
        ] {
            if a != b {
                return Err(usage(format!(
                    "merge: {} has {what} {a} but {} has {b}: shards of different sweeps",
                    d.display(),
                    d0.display()
                )));
            }
        }
        let meta = table::read_meta(&d.join("runs.parquet")).map_err(usage)?;
        if meta.spec_hash.as_deref() != Some(&i.spec_hash)
            || meta.version.as_deref() != Some(&i.version)
        {
            return Err(usage(format!(
                "merge: {}: runs.parquet and sweep.json disagree on the spec hash or version",
                d.display()
            )));
        }
        if i.shard_count != first.shard_count {
            return Err(usage(format!(
                "merge: {} is a shard of {} but {} of {}",
                d.display(),
                i.shard_count,
                d0.display(),
                first.shard_count
            )));
        }
    }
    let n = first.shard_count;
    for k in 0..n {
        let c = found.iter().filter(|(_, i)| i.shard_index == k).count();
        if c != 1 {
            return Err(usage(format!(
                "merge: shard {k}/{n} given {c} times (need each of the {n} shards once)"
            )));
        }
    }
    Ok(())
}

/// `orchestrator merge DIR... --out DIR`.
pub fn merge_cli(a: &MergeArgs) -> Result<(), CliError> {
    let dirs = shard_dirs(&a.dirs)?;
    let found: Vec<(PathBuf, SweepInfo)> = dirs
        .iter()
        .map(|d| read_info(d).map(|i| (d.clone(), i)))
        .collect::<Result<_, _>>()?;
    check_shards(&found)?;
    let first = found[0].1.clone();
    let t: toml::Table = first
        .spec_toml
        .parse()
        .map_err(|e: toml::de::Error| usage(format!("merge: spec in sweep.json: {e}")))?;
    let spec = Spec::from_table(t)?;
    if spec.hash() != first.spec_hash {
        return Err(usage(
            "merge: the spec in sweep.json does not match its hash (written by another version?)",
        ));
    }
    let mut rows = Vec::new();
    for (d, _) in &found {
        rows.extend(table::read(&d.join("runs.parquet"), &spec).map_err(usage)?);
    }
    let pos = |r: &RunRow| {
        let s = spec
            .scenarios
            .iter()
            .position(|s| *s == r.scenario)
            .unwrap_or(usize::MAX);
        let v = spec
            .variants
            .iter()
            .position(|v| v.name == r.law)
            .unwrap_or(usize::MAX);
        (r.run, s, v)
    };
    rows.sort_by_key(pos);
    std::fs::create_dir_all(&a.out).map_err(|source| CliError::Output {
        path: a.out.clone(),
        what: "cannot create folder",
        source,
    })?;
    eprintln!("merge: {} shards, {} rows", found.len(), rows.len());
    let info = SweepInfo {
        shard_index: 0,
        shard_count: 1,
        ..first
    };
    write_results(&a.out, &spec, &info, &rows, !a.no_plots)
}
