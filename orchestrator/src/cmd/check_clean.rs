//! `orchestrator check-clean [RUN_ID] [--orphans]`: nothing of a run is
//! left behind; with `--orphans`, the iceoryx2 node files of dead processes
//! (of any run) are listed and removed.

use crate::error::CliError;
use crate::say;

#[derive(Debug, clap::Args)]
pub struct CheckCleanArgs {
    /// Run id (16 hex digits) as written in latency.json.
    #[arg(required_unless_present = "orphans")]
    pub run_id: Option<String>,
    /// List and remove node files of dead processes (of any run, or none).
    #[arg(long)]
    pub orphans: bool,
}

pub fn check_clean(run_id: Option<&str>, orphans: bool) -> Result<(), CliError> {
    if orphans {
        check_orphans()?;
    }
    run_id.map_or(Ok(()), check_run_clean)
}

/// `check-clean --orphans`: list and remove node files whose owner is dead.
fn check_orphans() -> Result<(), CliError> {
    use quad_wire::transport::{self, OrphanScope};
    for n in transport::orphan_nodes() {
        let name = n.name.as_deref().unwrap_or("(no name)");
        say!(
            "orphan: node {} {name} of dead pid {}: {} files",
            n.id,
            n.pid,
            n.files.len()
        );
    }
    // iceoryx2's own clean-up first (it also removes the ports of complete nodes).
    transport::cleanup_dead_nodes();
    let report = transport::remove_orphan_nodes(OrphanScope::All);
    for f in &report.failed {
        say!("not removed: {f}");
    }
    let left = transport::orphan_nodes();
    if left.is_empty() {
        say!("no orphan node left");
        return Ok(());
    }
    Err(CliError::Failed(format!(
        "{} orphan nodes left",
        left.len()
    )))
}

fn check_run_clean(run_id: &str) -> Result<(), CliError> {
    let id = parse_run_id(run_id)?;
    let mut found: Vec<String> = quad_wire::host::processes_mentioning(run_id)
        .into_iter()
        .map(|(pid, cmd)| format!("process {pid}: {cmd}"))
        .collect();
    found.extend(quad_wire::transport::leftovers(id));
    if found.is_empty() {
        say!("run {run_id}: no process and no shared-memory resource left");
        return Ok(());
    }
    for f in &found {
        say!("left behind: {f}");
    }
    Err(CliError::Failed(format!(
        "run {run_id}: {} things left behind",
        found.len()
    )))
}

/// A run id as `launch` prints it (16 hex digits).
pub fn parse_run_id(run_id: &str) -> Result<u64, CliError> {
    u64::from_str_radix(run_id, 16)
        .map_err(|_| CliError::Usage(format!("`{run_id}` is not a run id (16 hex digits)")))
}
