//! Node files whose owner process is dead ("orphans"), whatever state they
//! are in. A stage SIGKILLed during start-up can leave, in iceoryx2's node
//! folder, a complete monitor beside a node folder that holds only a
//! `service_tag` or `port_tag` (its details file already gone): iceoryx2's
//! own clean-up gives up on such a node, and, carrying no name, no run's
//! leftovers check sees it. The owner is the process whose id is in the
//! node id (bits 64..96 of iceoryx2's `UniqueSystemId`: seconds,
//! nanoseconds, pid, counter); a node whose owner still runs is never
//! touched, so nodes of live processes (other runs, other programs) are safe.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use iceoryx2::prelude::*;

use crate::host::process_alive;

/// The node files of one node id whose owner process is gone.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OrphanNode {
    /// iceoryx2 node id (the node folder's name).
    pub id: u128,
    /// The owner (creating) process, dead.
    pub pid: u32,
    /// Node name from its details file, when there is one.
    pub name: Option<String>,
    /// Whether iceoryx2 can still remove it itself: its monitor is complete
    /// and its details file is there (see [`OrphanScope`]).
    pub complete: bool,
    /// Its files: the node folder's entries, the folder, its monitor files.
    pub files: Vec<PathBuf>,
}

/// Which orphans [`remove_orphan_nodes`] removes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrphanScope {
    /// Only those iceoryx2 cannot remove (no complete monitor or no details
    /// file): what every clean-up does after iceoryx2's own pass, which
    /// removes the complete ones with their ports in the services.
    Broken,
    /// Every orphan, complete or not (`orchestrator check-clean --orphans`).
    All,
}

/// A file or folder of an orphan that could not be removed.
#[derive(Debug, thiserror::Error)]
#[error("cannot remove {}: {source}", path.display())]
pub struct RemoveFailure {
    /// The file or folder.
    pub path: PathBuf,
    /// Why it could not be removed.
    #[source]
    pub source: std::io::Error,
}

/// What [`remove_orphan_nodes`] did.
#[derive(Debug, Default)]
pub struct OrphanReport {
    /// The orphans it removed (all their files gone).
    pub removed: Vec<OrphanNode>,
    /// What it could not remove.
    pub failed: Vec<RemoveFailure>,
}

/// The node id a file or folder of iceoryx2's node folder belongs to: the
/// folder `<id>`, or `<prefix><id>.node_monitor[_context|_owner_lock]`.
fn node_id_of(file_name: &str, prefix: &str) -> Option<u128> {
    if let Ok(id) = file_name.parse::<u128>() {
        return Some(id);
    }
    let rest = file_name.strip_prefix(prefix)?;
    let (id, kind) = rest.split_once('.')?;
    kind.starts_with("node_monitor")
        .then(|| id.parse().ok())
        .flatten()
}

/// Every node on this machine whose owner process is dead, with its files.
pub fn orphan_nodes() -> Vec<OrphanNode> {
    let dir = super::node_dir();
    let prefix = Config::global_config().global.prefix.to_string();
    let Ok(rd) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut by_id: BTreeMap<u128, Vec<PathBuf>> = BTreeMap::new();
    for e in rd.flatten() {
        if let Some(id) = e.file_name().to_str().and_then(|n| node_id_of(n, &prefix)) {
            by_id.entry(id).or_default().push(e.path());
        }
    }
    by_id
        .into_iter()
        .filter_map(|(id, entries)| orphan(&dir, &prefix, id, entries))
        .collect()
}

/// The [`OrphanNode`] of `id` (with its `entries` in the node folder), if its owner is dead.
fn orphan(dir: &Path, prefix: &str, id: u128, entries: Vec<PathBuf>) -> Option<OrphanNode> {
    let pid = (id >> 64) as u32;
    if pid == std::process::id() || process_alive(pid) {
        return None;
    }
    let folder = dir.join(id.to_string());
    let name = super::clean::details_name(&folder);
    let details = std::fs::read_dir(&folder)
        .into_iter()
        .flatten()
        .flatten()
        .any(|e| e.file_name().to_string_lossy().ends_with(".details"));
    let monitor = dir.join(format!("{prefix}{id}.node_monitor"));
    let complete = details && super::clean::monitor_complete(&monitor);
    let mut files = Vec::new();
    for p in entries {
        if p.is_dir() {
            let inside = std::fs::read_dir(&p).into_iter().flatten().flatten();
            files.extend(inside.map(|e| e.path()));
        }
        files.push(p);
    }
    Some(OrphanNode {
        id,
        pid,
        name,
        complete,
        files,
    })
}

/// Removes the orphans of `scope` (files first, then the node folder) and
/// reports what it removed and what it could not. A file already gone (e.g.
/// removed by another process's clean-up meanwhile) is not a failure.
pub fn remove_orphan_nodes(scope: OrphanScope) -> OrphanReport {
    let mut report = OrphanReport::default();
    for node in orphan_nodes() {
        if scope == OrphanScope::Broken && node.complete {
            continue;
        }
        let before = report.failed.len();
        // Files before folders: the folder's entries come before the folder.
        for p in &node.files {
            let r = match p.is_dir() {
                true => std::fs::remove_dir(p),
                false => std::fs::remove_file(p),
            };
            match r {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    report.failed.push(RemoveFailure {
                        path: p.clone(),
                        source: e,
                    })
                }
                _ => {}
            }
        }
        if report.failed.len() == before {
            report.removed.push(node);
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_files_are_told_by_their_id() {
        let p = "iox2_";
        assert_eq!(node_id_of("1234", p), Some(1234));
        assert_eq!(node_id_of("iox2_1234.node_monitor", p), Some(1234));
        assert_eq!(node_id_of("iox2_1234.node_monitor_context", p), Some(1234));
        assert_eq!(
            node_id_of("iox2_1234.node_monitor_owner_lock", p),
            Some(1234)
        );
        assert_eq!(node_id_of("iox2_1234.service_tag", p), None);
        assert_eq!(node_id_of("other_1234.node_monitor", p), None);
        assert_eq!(node_id_of("iox2_abc.node_monitor", p), None);
    }

    /// A node folder with a `port_tag` only, owned by `pid`.
    fn fake_node(pid: u32) -> (u128, PathBuf) {
        let low = u128::from(crate::wire::monotonic_ns());
        let id = (u128::from(pid) << 64) | (low & 0xffff_ffff_ffff_ffff);
        let folder = super::super::node_dir().join(id.to_string());
        std::fs::create_dir_all(&folder).expect("node folder");
        std::fs::write(folder.join("iox2_1.port_tag"), b"").expect("tag");
        (id, folder)
    }

    #[test]
    fn an_orphan_is_removed_and_a_node_of_a_live_process_kept() {
        // A process that has ended: its pid is dead (until reused, which
        // only makes this node look alive and kept).
        let mut child = std::process::Command::new("true").spawn().expect("true");
        let dead = child.id();
        child.wait().expect("reap");
        let (dead_id, dead_dir) = fake_node(dead);
        let (live_id, live_dir) = fake_node(std::process::id());
        let found = orphan_nodes();
        assert!(!found.iter().any(|n| n.id == live_id), "{found:?}");
        if let Some(n) = found.iter().find(|n| n.id == dead_id) {
            assert!(!n.complete && n.pid == dead && n.files.len() == 2, "{n:?}");
        }
        let report = remove_orphan_nodes(OrphanScope::Broken);
        assert!(report.failed.is_empty(), "{:?}", report.failed);
        assert!(!dead_dir.exists() || process_alive(dead), "orphan kept");
        assert!(live_dir.exists(), "a live process's node removed");
        assert!(!report.removed.iter().any(|n| n.id == live_id));
        std::fs::remove_dir_all(&live_dir).expect("clean up");
    }
}
