//! A shard in progress: the rows of finished runs go to disk every few
//! seconds, so that a shard killed at any point (SIGKILL, a node lost, a
//! scheduler's time limit) loses at most the runs of the last few seconds,
//! and `sweep … --resume` flies only the runs that are missing.
//!
//! Layout of a shard folder while it flies:
//!
//! * `parts/info.json`: the shard's [`SweepInfo`] (spec hash, build, shard),
//!   written first, checked by `--resume`;
//! * `parts/part-NNNNNN.parquet`: the rows of whole runs (each run in one
//!   part only), written as `.part-NNNNNN.tmp`, synced, then renamed, so a
//!   part is whole or absent whatever stops the process.
//!
//! A finished shard has `runs.parquet`, then `sweep.json` (written last,
//! each atomically) and no `parts/`. `runs.parquet` is always written from
//! the rows read back from the parts, sorted, in one go: an interrupted and
//! resumed shard writes the same bytes as one that was never interrupted.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::row::{sort_rows, RunRow};
use crate::shard::Shard;
use crate::spec::Spec;
use crate::table::{self, TableError};
use crate::SweepInfo;

/// The folder of a shard's parts, inside the shard folder.
pub const PARTS: &str = "parts";
/// The shard's description inside [`PARTS`].
pub const PARTS_INFO: &str = "info.json";

/// Why a shard's parts could not be written or resumed.
#[derive(Debug, thiserror::Error)]
pub enum PartsError {
    /// The folder holds the parts of a sweep, and `--resume` was not given.
    #[error("{}: an interrupted sweep is there ({PARTS}/): add --resume to finish it, or remove the folder", .0.display())]
    Interrupted(PathBuf),
    /// `--resume` on the parts of another sweep.
    #[error("--resume: {}: {what} is `{theirs}` but this sweep's is `{ours}`: not the same sweep", path.display())]
    Mismatch {
        /// The parts' `info.json`.
        path: PathBuf,
        /// What differs (spec hash, build, shard).
        what: &'static str,
        /// Its value on disk.
        theirs: String,
        /// This sweep's.
        ours: String,
    },
    /// A part holding a run with too few or too many rows.
    #[error("--resume: {}: run {run} has {rows} rows, expected {expected}", path.display())]
    Rows {
        /// The part.
        path: PathBuf,
        /// The run.
        run: u64,
        /// Its rows in the part.
        rows: usize,
        /// One per scenario and controller.
        expected: u64,
    },
    /// A run in two parts.
    #[error("--resume: {}: run {run} is also in an earlier part", path.display())]
    Twice {
        /// The later part.
        path: PathBuf,
        /// The run.
        run: u64,
    },
    /// A part holding a run of another shard.
    #[error("--resume: {}: run {run} is not a run of shard {index}/{count}", path.display())]
    NotOurs {
        /// The part.
        path: PathBuf,
        /// The run.
        run: u64,
        /// This shard's index.
        index: u64,
        /// The number of shards.
        count: u64,
    },
    /// Reading or writing the parts.
    #[error("{op} {}: {source}", path.display())]
    Io {
        /// `reading`, `writing` ...
        op: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// The parts' `info.json` is not what a sweep writes.
    #[error("{}: {source}", path.display())]
    Json {
        /// The `info.json`.
        path: PathBuf,
        /// What the JSON parser said.
        #[source]
        source: serde_json::Error,
    },
    /// A part could not be written or read.
    #[error(transparent)]
    Table(#[from] TableError),
}

impl PartsError {
    /// Refused input (a folder that holds another sweep, or parts that do
    /// not add up), as opposed to an I/O failure.
    pub fn is_usage(&self) -> bool {
        !matches!(self, PartsError::Io { .. } | PartsError::Table(_))
    }

    fn io(op: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> PartsError {
        let path = path.to_path_buf();
        move |source| PartsError::Io { op, path, source }
    }
}

/// Write `bytes` to `path` atomically: a temporary file beside it, synced, renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), std::io::Error> {
    let tmp = tmp_beside(path);
    std::fs::write(&tmp, bytes)?;
    std::fs::File::open(&tmp)?.sync_all()?;
    std::fs::rename(&tmp, path)
}

/// `DIR/.NAME.tmp` for `DIR/NAME`.
pub fn tmp_beside(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{}.tmp", name.unwrap_or_default()))
}

/// Read a `sweep.json` / `parts/info.json`.
pub fn read_info(path: &Path) -> Result<SweepInfo, PartsError> {
    let text = std::fs::read_to_string(path).map_err(PartsError::io("reading", path))?;
    serde_json::from_str(&text).map_err(|source| PartsError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// The parts of one shard being flown: what is on disk, and the rows of
/// the runs finished since the last flush.
pub struct Parts {
    dir: PathBuf,
    spec: Spec,
    /// Files whose rows are done: the parts (and, for a finished shard
    /// resumed, its `runs.parquet`).
    files: Vec<PathBuf>,
    next: u64,
    buf: Vec<RunRow>,
    last: Instant,
    every: Duration,
}

impl Parts {
    /// Open the shard folder `shard_dir` for the shard `info` of `spec`,
    /// flushing every `every`. Without `resume`, a `parts/` there is
    /// refused; with it, the runs already on disk (in `parts/`, or the
    /// whole shard when it finished) are checked and returned: fly only
    /// the others.
    pub fn open(
        shard_dir: &Path,
        spec: &Spec,
        info: &SweepInfo,
        resume: bool,
        every: Duration,
    ) -> Result<(Parts, BTreeSet<u64>), PartsError> {
        let dir = shard_dir.join(PARTS);
        let finished = shard_dir.join("sweep.json");
        let old = tmp_beside(&dir);
        if old.is_dir() {
            // Parts of a finished shard, killed while they were removed.
            std::fs::remove_dir_all(&old).map_err(PartsError::io("removing", &old))?;
        }
        if dir.is_dir() && !dir.join(PARTS_INFO).is_file() && !has_parts(&dir)? {
            // Stopped before its description was written: nothing was flown
            // (parts come after it), only a temporary file may be there.
            std::fs::remove_dir_all(&dir).map_err(PartsError::io("removing", &dir))?;
        }
        let mut p = Parts {
            dir: dir.clone(),
            spec: spec.clone(),
            files: Vec::new(),
            next: 0,
            buf: Vec::new(),
            last: Instant::now(),
            every,
        };
        if dir.is_dir() {
            if !resume {
                return Err(PartsError::Interrupted(shard_dir.to_path_buf()));
            }
            check_info(&dir.join(PARTS_INFO), info)?;
            p.files = p.scan()?;
        } else if resume && finished.is_file() && shard_dir.join("runs.parquet").is_file() {
            check_info(&finished, info)?;
            p.files = vec![shard_dir.join("runs.parquet")];
        }
        let done = p.done_runs(info)?;
        if !dir.is_dir() {
            // Not finished until `sweep.json` is written again.
            remove_if_there(&finished)?;
            std::fs::create_dir_all(&dir).map_err(PartsError::io("creating", &dir))?;
            let text = serde_json::to_string_pretty(info).map_err(|source| PartsError::Json {
                path: dir.join(PARTS_INFO),
                source,
            })?;
            let path = dir.join(PARTS_INFO);
            write_atomic(&path, (text + "\n").as_bytes())
                .map_err(PartsError::io("writing", &path))?;
        }
        Ok((p, done))
    }

    /// The whole parts of `parts/` in order (leftover temporary files are removed).
    fn scan(&mut self) -> Result<Vec<PathBuf>, PartsError> {
        let mut files = Vec::new();
        let rd = std::fs::read_dir(&self.dir).map_err(PartsError::io("reading", &self.dir))?;
        for e in rd {
            let path = e.map_err(PartsError::io("reading", &self.dir))?.path();
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
            let name = name.unwrap_or_default();
            if name.ends_with(".tmp") {
                std::fs::remove_file(&path).map_err(PartsError::io("removing", &path))?;
            } else if let Some(n) = name
                .strip_prefix("part-")
                .and_then(|n| n.strip_suffix(".parquet"))
                .and_then(|n| n.parse::<u64>().ok())
            {
                self.next = self.next.max(n + 1);
                files.push(path);
            }
        }
        files.sort();
        Ok(files)
    }

    /// The runs in [`Parts::files`], each checked: whole, once, of this shard.
    fn done_runs(&self, info: &SweepInfo) -> Result<BTreeSet<u64>, PartsError> {
        let per_run = (self.spec.scenarios.len() * self.spec.variants.len()) as u64;
        let shard = Shard {
            index: info.shard_index,
            count: info.shard_count,
            source: crate::shard::Source::None,
        };
        let mut done = BTreeSet::new();
        for f in &self.files {
            let mut counts = std::collections::BTreeMap::<u64, usize>::new();
            for r in table::read(f, &self.spec)? {
                *counts.entry(r.run).or_default() += 1;
            }
            for (run, rows) in counts {
                let path = f.clone();
                if rows as u64 != per_run {
                    return Err(PartsError::Rows {
                        path,
                        run,
                        rows,
                        expected: per_run,
                    });
                }
                if !shard.owns(run) || run >= self.spec.runs {
                    return Err(PartsError::NotOurs {
                        path,
                        run,
                        index: shard.index,
                        count: shard.count,
                    });
                }
                if !done.insert(run) {
                    return Err(PartsError::Twice { path, run });
                }
            }
        }
        Ok(done)
    }

    /// Keep the rows of one finished run; write a part when the last one
    /// is `every` old.
    pub fn push(&mut self, rows: Vec<RunRow>) -> Result<(), PartsError> {
        self.buf.extend(rows);
        if self.last.elapsed() >= self.every {
            self.flush()?;
        }
        Ok(())
    }

    /// Write the rows kept since the last part as a new part (nothing when none).
    pub fn flush(&mut self) -> Result<(), PartsError> {
        self.last = Instant::now();
        if self.buf.is_empty() {
            return Ok(());
        }
        let path = self.dir.join(format!("part-{:06}.parquet", self.next));
        let tmp = tmp_beside(&path);
        table::write(&tmp, &self.spec, &self.buf)?;
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&tmp, &path))
            .map_err(PartsError::io("writing", &path))?;
        self.next += 1;
        self.files.push(path);
        self.buf.clear();
        Ok(())
    }

    /// Flush, then every row of the shard read back from disk, in the
    /// order of the unsharded sweep.
    pub fn rows(&mut self) -> Result<Vec<RunRow>, PartsError> {
        self.flush()?;
        let mut rows = Vec::new();
        for f in &self.files {
            rows.extend(table::read(f, &self.spec)?);
        }
        sort_rows(&self.spec, &mut rows);
        Ok(rows)
    }

    /// Remove `parts/`, once `runs.parquet` and `sweep.json` are written.
    /// Renamed out of the way first, so that a process killed while it
    /// removes never leaves a `parts/` that has lost its description.
    pub fn remove(self) -> Result<(), PartsError> {
        let old = tmp_beside(&self.dir);
        std::fs::rename(&self.dir, &old).map_err(PartsError::io("renaming", &self.dir))?;
        std::fs::remove_dir_all(&old).map_err(PartsError::io("removing", &old))
    }
}

/// Whether `dir` holds a part file.
fn has_parts(dir: &Path) -> Result<bool, PartsError> {
    let rd = std::fs::read_dir(dir).map_err(PartsError::io("reading", dir))?;
    for e in rd {
        let e = e.map_err(PartsError::io("reading", dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("part-") && name.ends_with(".parquet") {
            return Ok(true);
        }
    }
    Ok(false)
}

fn remove_if_there(path: &Path) -> Result<(), PartsError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(PartsError::io("removing", path)(e))
        }
        _ => Ok(()),
    }
}

/// Check that the shard described at `path` is the shard `ours`.
fn check_info(path: &Path, ours: &SweepInfo) -> Result<(), PartsError> {
    let theirs = read_info(path)?;
    let fields = [
        ("the spec hash", theirs.spec_hash, ours.spec_hash.clone()),
        ("the build", theirs.version, ours.version.clone()),
        (
            "the shard",
            format!("{}/{}", theirs.shard_index, theirs.shard_count),
            format!("{}/{}", ours.shard_index, ours.shard_count),
        ),
        (
            "the sweep id",
            theirs.sweep_id.unwrap_or_default(),
            ours.sweep_id.clone().unwrap_or_default(),
        ),
    ];
    for (what, theirs, ours) in fields {
        if theirs != ours {
            return Err(PartsError::Mismatch {
                path: path.to_path_buf(),
                what,
                theirs,
                ours,
            });
        }
    }
    Ok(())
}
