//! Housekeeping after crashes: removing what dead iceoryx2 nodes left
//! (including nodes a process was killed while creating, [`HalfCreatedNode`]),
//! releasing an idle domain, and listing a run's leftovers.

use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use super::{quiet_iceoryx2_logs, Futex, Ipc};
use crate::wire;

/// Removes the stale resources of every dead iceoryx2 node on this machine
/// (process gone without dropping its node, e.g. SIGKILL), every
/// [`HalfCreatedNode`] whose creator is gone, and then every node iceoryx2
/// cannot remove whose owner is gone ([`super::OrphanScope::Broken`]). Returns how many nodes were
/// cleaned. Safe to call at any time; alive nodes are untouched.
pub fn cleanup_dead_nodes() -> usize {
    quiet_iceoryx2_logs();
    remove_stuck_dynamic_segments();
    let mut dead = Vec::new();
    let _ = iceoryx2::node::Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let mut cleaned = remove_half_created_nodes();
    for view in dead {
        let id = view.id().value();
        let without_details = view.details().is_none();
        match view.blocking_remove_stale_resources(Duration::from_millis(500)) {
            Ok(_) => cleaned += 1,
            Err(_) if without_details => cleaned += usize::from(remove_abandoned_node(id)),
            Err(_) => {}
        }
    }
    // What iceoryx2 gave up on (e.g. a stage killed during start-up) and
    // whose owner is gone can never be finished: remove its files.
    cleaned += super::remove_orphan_nodes(super::OrphanScope::Broken)
        .removed
        .len();
    cleaned + remove_dead_listener_events::<Ipc>() + remove_dead_listener_events::<Futex>()
}

/// The creating pids of every wake-up event of service type `S` on this machine.
#[cfg(test)]
pub(super) fn listener_event_pids<S: iceoryx2::service::Service>() -> Vec<u32> {
    use iceoryx2_cal::named_concept::NamedConceptMgmt;
    <S::Event as NamedConceptMgmt>::list_cfg(&event_cfg::<S>())
        .unwrap_or_default()
        .iter()
        .filter_map(|n| listener_pid(n.as_bytes()))
        .collect()
}

/// Where and how iceoryx2 names the wake-up events of service type `S`
/// (its own `event_config`, which is crate-private).
fn event_cfg<S: iceoryx2::service::Service>(
) -> <S::Event as iceoryx2_cal::named_concept::NamedConceptMgmt>::Configuration {
    use iceoryx2_cal::named_concept::{NamedConceptConfiguration, NamedConceptMgmt};
    let config = Config::global_config();
    <<S::Event as NamedConceptMgmt>::Configuration>::default()
        .prefix(&config.global.prefix)
        .suffix(&config.global.service.event_connection_suffix)
        .path_hint(config.global.root_path())
}

/// The creating pid of the listener an event is named after (its id in decimal).
fn listener_pid(name: &[u8]) -> Option<u32> {
    let id = std::str::from_utf8(name).ok()?.parse::<u128>().ok()?;
    Some(pid_of_system_id(id))
}

/// The creating process of an iceoryx2 `UniqueSystemId` (node, port and
/// listener ids): bits 64..96 (the id is `seconds, nanoseconds, pid, counter`).
pub(super) fn pid_of_system_id(id: u128) -> u32 {
    (id >> 64) as u32
}

/// Removes every wake-up event of service type `S` whose listener's process
/// is gone: what iceoryx2's clean-up of a dead node leaves when it runs with
/// the other service type. A dead listener's event is removed through the
/// cleaning node's own type (`remove_connection_of_listener::<S>`), so a
/// dead futex-event node cleaned by a socket-event process (iceoryx2 cleans
/// dead nodes whenever a node is created) left its semaphore segments
/// (`/dev/shm/iox2_<listener id>.event{,_mgmt}`) for ever, and the other way
/// round its unix socket. An event is named after its listener's id, which
/// carries the creating pid; one whose pid is alive (or reused) is kept.
/// Returns how many were removed.
pub fn remove_dead_listener_events<S: iceoryx2::service::Service>() -> usize {
    use iceoryx2_cal::named_concept::NamedConceptMgmt;
    let cfg = event_cfg::<S>();
    let Ok(names) = <S::Event as NamedConceptMgmt>::list_cfg(&cfg) else {
        return 0;
    };
    names
        .iter()
        .filter(|n| listener_pid(n.as_bytes()).is_some_and(|pid| !crate::host::process_alive(pid)))
        // SAFETY: the event's listener process is gone, so nobody uses it.
        .filter(|n| unsafe { <S::Event as NamedConceptMgmt>::remove_cfg(n, &cfg) }.unwrap_or(false))
        .count()
}

/// How old an empty, unreadable dynamic segment must be to count as abandoned.
const STUCK_AFTER: Duration = Duration::from_secs(10);

/// Removes every `/dev/shm/iox2_*.dynamic` that is empty (0 bytes) and not
/// readable by its owner (mode `--w-------`: iceoryx2 creates a service's
/// dynamic config so, sizes it at once and makes it readable once
/// initialised) and older than `STUCK_AFTER` (10 s): what a process killed
/// between creating and sizing the segment leaves. Run as root, iceoryx2
/// 0.10 opens such a segment in spite of its mode, finds a zero size
/// (`MappingSizeIsZero`) and retries every millisecond **without** its
/// timeout check (iceoryx2-cal `posix_shared_memory::Builder::open_impl`),
/// so `Service::list` (and with it [`release_idle_domain`], [`leftovers`],
/// every later run's clean-up) hangs for ever. Returns how many were removed.
pub fn remove_stuck_dynamic_segments() -> usize {
    use std::os::unix::fs::PermissionsExt;
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    rd.flatten()
        .filter(|e| {
            let n = e.file_name();
            let n = n.to_string_lossy();
            n.starts_with("iox2_") && n.ends_with(".dynamic")
        })
        .filter(|e| {
            e.metadata().is_ok_and(|m| {
                m.len() == 0
                    && m.permissions().mode() & 0o400 == 0
                    && m.modified()
                        .ok()
                        .and_then(|t| t.elapsed().ok())
                        .is_some_and(|age| age > STUCK_AFTER)
            })
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// A node that was never finished: its folder `<root>/nodes/<id>/` exists
/// but its monitor (`<root>/nodes/<prefix><id>.node_monitor`) does not.
/// iceoryx2 creates a node's folder and details file *before* its monitor
/// token, so a process killed in between leaves this behind; `Node::list`
/// (which enumerates monitors) never sees it and iceoryx2's clean-up never
/// removes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HalfCreatedNode {
    /// iceoryx2 node id (the folder's name).
    pub id: u128,
    /// The creating process (bits 64..96 of the id: iceoryx2's
    /// `UniqueSystemId` is `seconds, nanoseconds, pid, counter`).
    pub pid: u32,
    /// Node name from the details file, when that was written completely.
    pub name: Option<String>,
    /// Whether the creating process is still running.
    pub owner_alive: bool,
    /// The node's folder.
    pub dir: std::path::PathBuf,
}

/// iceoryx2's node folder (`/tmp/iceoryx2/nodes` by default): one
/// sub-folder per node id, beside the nodes' monitor files.
pub fn node_dir() -> std::path::PathBuf {
    quiet_iceoryx2_logs();
    std::path::PathBuf::from(Config::global_config().global.node_dir().to_string())
}

/// Every [`HalfCreatedNode`] on this machine.
pub fn half_created_nodes() -> Vec<HalfCreatedNode> {
    let node_dir = node_dir();
    let prefix = Config::global_config().global.prefix.to_string();
    let Ok(rd) = std::fs::read_dir(&node_dir) else {
        return Vec::new();
    };
    let mut v = Vec::new();
    for e in rd.flatten() {
        let dir = e.path();
        let Some(id) = e.file_name().to_str().and_then(|n| n.parse::<u128>().ok()) else {
            continue;
        };
        if !dir.is_dir() || monitor_complete(&node_dir.join(format!("{prefix}{id}.node_monitor"))) {
            continue;
        }
        let pid = pid_of_system_id(id);
        v.push(HalfCreatedNode {
            id,
            pid,
            name: details_name(&dir),
            owner_alive: crate::host::process_alive(pid),
            dir,
        });
    }
    v
}

/// Whether a node's monitor exists and is initialised. iceoryx2 creates the
/// monitor files write-only (`--w-------`) and makes them readable once
/// initialised: a process killed in between leaves a monitor that `Node::list`
/// cannot classify as dead, so iceoryx2's clean-up never removes that node
/// (seen in `stage_shell::a_stage_killed_while_creating_its_node_*`, 3 of 5 runs).
pub(super) fn monitor_complete(monitor: &std::path::Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(monitor).is_ok_and(|m| m.permissions().mode() & 0o400 != 0)
}

/// `name = "..."` of a node's details file (TOML written by iceoryx2), if complete.
pub(super) fn details_name(dir: &std::path::Path) -> Option<String> {
    let rd = std::fs::read_dir(dir).ok()?;
    let file = rd
        .flatten()
        .find(|e| e.file_name().to_string_lossy().ends_with(".details"))?;
    let text = std::fs::read_to_string(file.path()).ok()?;
    text.lines().find_map(|l| {
        let rest = l
            .trim()
            .strip_prefix("name")?
            .trim_start()
            .strip_prefix('=')?;
        Some(rest.trim().trim_matches('"').to_string())
    })
}

/// Removes every [`HalfCreatedNode`] whose creating process is gone (it can
/// never be finished). Returns how many were removed. A pid reused by
/// another process keeps its node until that process ends, too.
pub fn remove_half_created_nodes() -> usize {
    let node_dir = node_dir();
    let prefix = Config::global_config().global.prefix.to_string();
    half_created_nodes()
        .into_iter()
        .filter(|n| !n.owner_alive && std::fs::remove_dir_all(&n.dir).is_ok())
        .inspect(|n| {
            // Its monitor files, if it got as far as creating them.
            for suffix in ["", "_context", "_owner_lock"] {
                let _ = std::fs::remove_file(
                    node_dir.join(format!("{prefix}{}.node_monitor{suffix}", n.id)),
                );
            }
        })
        .count()
}

/// How old a half-removed node must be before it counts as abandoned.
const ABANDONED_AFTER: Duration = Duration::from_secs(60);

/// Removes what is left of a dead node whose details file is already gone
/// (seen after several processes cleaned the same dead node at once and one
/// gave up half-way): iceoryx2's own removal fails on it, and it would stay
/// for ever. Only once it is older than [`ABANDONED_AFTER`], so that a node
/// another process is removing right now is left alone.
fn remove_abandoned_node(id: u128) -> bool {
    let config = Config::global_config();
    let node_dir = std::path::PathBuf::from(config.global.node_dir().to_string());
    let dir = node_dir.join(id.to_string());
    let old = std::fs::metadata(&dir)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|age| age > ABANDONED_AFTER);
    if !old {
        return false;
    }
    let prefix = config.global.prefix.to_string();
    let _ = std::fs::remove_dir_all(&dir);
    for suffix in [
        "node_monitor",
        "node_monitor_context",
        "node_monitor_owner_lock",
    ] {
        let _ = std::fs::remove_file(node_dir.join(format!("{prefix}{id}.{suffix}")));
    }
    true
}

/// Removes iceoryx2's global management segment (`/dev/shm/iox2_*.global_mgmt`,
/// 16 bytes: a counter for unique node ids) when no iceoryx2 node and no
/// service exists on the machine any more, so that a finished run leaves
/// nothing in `/dev/shm`. iceoryx2 recreates it with the next node. Returns
/// whether it was removed. Called only by the last process of a run: the
/// orchestrator at the end of `launch` and `bench`, or a stage that outlived
/// its orchestrator (see `stage::main`).
///
/// # Why iceoryx2's `testing` module
///
/// iceoryx2 0.10 creates this segment without ownership (it is meant to
/// persist across processes) and offers no supported way to remove it: the
/// segment type is crate-private, `Node::cleanup_dead_nodes` /
/// `NodeView::blocking_remove_stale_resources` remove only the resources of
/// dead nodes, and a service's `remove_stale_resources` only its own. The one
/// public function that knows its name and storage type is
/// `iceoryx2::testing::remove_global_mgmt_segment`. Rebuilding that name by
/// hand through iceoryx2-cal (`NamedConceptMgmt::remove_cfg` with a copied
/// prefix, `node` and `.<version>.global_mgmt` suffix) would duplicate a
/// private naming scheme, which is worse. So the call stays, here only, and
/// only when the domain is idle; dropping it would cost 16 bytes in
/// `/dev/shm` that every later run reuses.
///
/// The check and the removal are not atomic: a node created by another
/// process in between keeps its open segment, and the next node creates a
/// new one whose counter restarts; node ids also carry the process id and
/// a timestamp, so they stay unique.
pub fn release_idle_domain() -> bool {
    quiet_iceoryx2_logs();
    remove_stuck_dynamic_segments();
    let config = Config::global_config();
    let mut busy = false;
    let _ = iceoryx2::node::Node::<Ipc>::list(config, |_| {
        busy = true;
        CallbackProgression::Stop
    });
    let _ = <Ipc as iceoryx2::service::Service>::list(config, |_| {
        busy = true;
        CallbackProgression::Stop
    });
    if busy {
        return false;
    }
    // SAFETY: no node exists in this domain, so no process uses the segment
    // (see the race note above).
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(config) }.unwrap_or(false)
}

/// What iceoryx2 still has of run `run_id`: services (static configs in
/// `<root>/services/`), nodes of the run (alive or dead, `<root>/nodes/<id>/`),
/// and every file in `/dev/shm` or `<root>` carrying the id of one of their
/// services or ports. Empty = clean. Root is `/tmp/iceoryx2` by default.
pub fn leftovers(run_id: u64) -> Vec<String> {
    quiet_iceoryx2_logs();
    remove_stuck_dynamic_segments();
    let mut out = Vec::new();
    let mut ids: Vec<String> = Vec::new();
    run_services(run_id, &mut out, &mut ids);
    run_nodes(run_id, &mut out, &mut ids);
    // Nodes of the run that were never finished (invisible to `Node::list`).
    let node_prefix = wire::node_name_prefix(run_id);
    for n in half_created_nodes() {
        if let Some(name) = n.name.as_deref().filter(|n| n.starts_with(&node_prefix)) {
            let owner = if n.owner_alive { "alive" } else { "dead" };
            out.push(format!(
                "node {name} (half-created: no monitor; creator pid {} {owner}; {})",
                n.pid,
                n.dir.display()
            ));
        }
    }
    out.extend(files_named_after(&ids));
    out
}

/// Services of run `run_id` (any protocol version) into `out`, their ids into `ids`.
fn run_services(run_id: u64, out: &mut Vec<String>, ids: &mut Vec<String>) {
    let run_hex = format!("/{run_id:016x}/");
    let _ = <Ipc as iceoryx2::service::Service>::list(Config::global_config(), |details| {
        let s = &details.static_details;
        let name = s.name().as_str();
        if name.starts_with(wire::NAMESPACE) && name.contains(&run_hex) {
            out.push(format!(
                "service {name} ({:?}, hash {})",
                s.messaging_pattern(),
                s.service_hash()
            ));
            ids.push(s.unique_service_id().value().to_string());
        }
        CallbackProgression::Continue
    });
}

/// Nodes of run `run_id` (alive or dead) into `out`; their ids and their
/// ports' ids (port tag files name them) into `ids`.
fn run_nodes(run_id: u64, out: &mut Vec<String>, ids: &mut Vec<String>) {
    let config = Config::global_config();
    let node_dir = config.global.node_dir().to_string();
    let node_prefix = wire::node_name_prefix(run_id);
    let prefix = config.global.prefix.to_string();
    let _ = iceoryx2::node::Node::<Ipc>::list(config, |state| {
        let (id, details, kind) = match &state {
            NodeState::Alive(v) => (v.id().value(), v.details().clone(), "alive"),
            NodeState::Dead(v) => (v.id().value(), v.details().clone(), "dead"),
            NodeState::Inaccessible(id) => (id.value(), None, "inaccessible"),
            NodeState::Undefined(id) => (id.value(), None, "undefined"),
        };
        let Some(name) = details.map(|d| d.name().as_str().to_string()) else {
            return CallbackProgression::Continue;
        };
        if name.starts_with(&node_prefix) {
            out.push(format!("node {name} ({kind}, id {id})"));
            let dir = std::path::Path::new(&node_dir).join(id.to_string());
            for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
                let f = e.file_name().to_string_lossy().to_string();
                if let Some(port) = f
                    .strip_prefix(&prefix)
                    .and_then(|r| r.strip_suffix(".port_tag"))
                {
                    ids.push(port.to_string());
                }
            }
            ids.push(id.to_string());
        }
        CallbackProgression::Continue
    });
}

/// Files in `/dev/shm` or iceoryx2's root named after one of `ids` (data
/// segments, connections, dynamic configs, event sockets, node dirs).
fn files_named_after(ids: &[String]) -> Vec<String> {
    if ids.is_empty() {
        return Vec::new();
    }
    let root = Config::global_config().global.root_path().to_string();
    let mut files = Vec::new();
    collect_files(std::path::Path::new("/dev/shm"), &mut files, 0);
    collect_files(std::path::Path::new(&root), &mut files, 0);
    files
        .into_iter()
        .filter(|f| {
            let file_name = f.rsplit('/').next().unwrap_or(f);
            ids.iter().any(|id| {
                file_name.split(['_', '.']).any(|part| part == id)
                    || f.split('/').any(|part| part == id)
            })
        })
        .map(|f| format!("file {f}"))
        .collect()
}

fn collect_files(dir: &std::path::Path, out: &mut Vec<String>, depth: u32) {
    if depth > 3 {
        return;
    }
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                collect_files(&p, out, depth + 1);
            } else {
                out.push(p.to_string_lossy().to_string());
            }
        }
    }
}
