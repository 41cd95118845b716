//! The figures `orchestrator bench --save` measured on this machine, for
//! `placement = "auto"` to choose from without measuring: one file
//! (`shapes.json` in [`dir`]) holding an entry per machine, keyed by CPU
//! model, online core count and kernel release. A run uses an entry only
//! when the key matches and it covers every candidate with the run's event;
//! otherwise it measures.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use quad_flight::config::{Placement, Wait, WakeEvent};

use super::{Candidate, Figures, Measured};

/// The file's name in [`dir`].
pub const FILE: &str = "shapes.json";

/// Which machine figures were measured on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MachineKey {
    /// The CPU model, from `/proc/cpuinfo`.
    pub cpu_model: String,
    /// Online cores.
    pub cores: usize,
    /// Kernel release.
    pub kernel: String,
}

impl MachineKey {
    /// This machine's key (from `/proc/cpuinfo`, `sysconf`, `/proc/sys/kernel/osrelease`).
    pub fn here() -> Self {
        let cpu_model = quad_latency::cpu_model();
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "unknown kernel".into());
        MachineKey {
            cpu_model,
            cores: super::online_cores(),
            kernel,
        }
    }
}

/// One measured shape as cached (a bench row).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CachedShape {
    /// As written in the config, e.g. `alternate`.
    pub placement: String,
    /// As written in the config, e.g. `block`.
    pub wait: String,
    /// The wake-up event, e.g. `futex`.
    pub event: String,
    /// What the bench measured of it.
    #[serde(flatten)]
    pub figures: CachedFigures,
}

/// [`Figures`] as stored.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CachedFigures {
    /// The bench's ticks per second.
    pub per_s: f64,
    /// The bench's median tick \[ns].
    pub p50_ns: u64,
    /// The bench's 99th-percentile tick \[ns].
    pub p99_ns: u64,
    /// Ticks measured.
    pub rounds: u64,
}

/// One machine's entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Which machine the figures are from.
    pub machine: MachineKey,
    /// When it was written [s since the Unix epoch].
    pub written_unix_s: u64,
    /// The bench rows.
    pub shapes: Vec<CachedShape>,
}

/// Why the cache could not be written.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// No folder to keep the cache in.
    #[error("no cache folder: set QUADPIPE_CACHE_DIR, XDG_CACHE_HOME or HOME")]
    NoDir,
    /// The file could not be written.
    #[error("writing {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why it could not be written.
        #[source]
        source: std::io::Error,
    },
    /// The entries could not be encoded.
    #[error("encoding the cache: {0}")]
    Json(#[from] serde_json::Error),
}

/// The cache folder: `$QUADPIPE_CACHE_DIR`, else `$XDG_CACHE_HOME/quadpipe`,
/// else `$HOME/.cache/quadpipe`.
pub fn dir() -> Option<PathBuf> {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("QUADPIPE_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("quadpipe")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("quadpipe")))
}

fn read_entries(path: &std::path::Path) -> Vec<Entry> {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

/// Write (or replace) this machine's entry; returns the file's path.
pub fn save(shapes: Vec<CachedShape>) -> Result<PathBuf, CacheError> {
    let dir = dir().ok_or(CacheError::NoDir)?;
    let path = dir.join(FILE);
    let machine = MachineKey::here();
    let mut entries = read_entries(&path);
    entries.retain(|e| e.machine != machine);
    entries.push(Entry {
        machine,
        written_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
        shapes,
    });
    let text = serde_json::to_string_pretty(&entries)?;
    std::fs::create_dir_all(&dir)
        .and_then(|_| std::fs::write(&path, text))
        .map_err(|source| CacheError::Write {
            path: path.clone(),
            source,
        })?;
    Ok(path)
}

/// The figures of every candidate with `event` from this machine's entry,
/// if the file has one and it covers them all.
pub fn lookup(cands: &[Candidate], event: WakeEvent) -> Option<(PathBuf, Vec<Measured>)> {
    let path = dir()?.join(FILE);
    let machine = MachineKey::here();
    let entry = read_entries(&path)
        .into_iter()
        .find(|e| e.machine == machine)?;
    let found = covered(&entry.shapes, cands, event)?;
    Some((path, found))
}

/// Each candidate's cached figures with `event`, `None` when one is missing.
pub fn covered(
    shapes: &[CachedShape],
    cands: &[Candidate],
    event: WakeEvent,
) -> Option<Vec<Measured>> {
    cands
        .iter()
        .map(|c| {
            shapes.iter().find(|s| same(s, c, event)).map(|s| Measured {
                candidate: *c,
                figures: Ok(Figures {
                    per_s: s.figures.per_s,
                    p50_ns: s.figures.p50_ns,
                    // The bench keeps no p90 (only lockstep reads the cache).
                    p90_ns: s.figures.p99_ns,
                    p99_ns: s.figures.p99_ns,
                    rounds: s.figures.rounds,
                }),
            })
        })
        .collect()
}

fn same(s: &CachedShape, c: &Candidate, event: WakeEvent) -> bool {
    s.placement.parse::<Placement>().ok() == Some(c.placement)
        && s.wait.parse::<Wait>().ok() == Some(c.wait)
        && s.event.parse::<WakeEvent>().ok() == Some(event)
}
