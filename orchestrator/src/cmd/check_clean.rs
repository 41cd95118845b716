//! `orchestrator check-clean RUN_ID`: nothing of a run is left behind.

use crate::error::CliError;
use crate::say;

pub fn check_clean(run_id: &str) -> Result<(), CliError> {
    let id = u64::from_str_radix(run_id, 16)
        .map_err(|_| CliError::Usage(format!("`{run_id}` is not a run id (16 hex digits)")))?;
    let mut found: Vec<String> = quad_wire::stage::processes_mentioning(run_id)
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
