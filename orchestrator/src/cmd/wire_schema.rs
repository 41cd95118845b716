//! `orchestrator wire-schema`: the wire as JSON on stdout.

use crate::error::CliError;
use crate::say;

/// `wire-schema`: the wire as JSON on stdout (see `quad_wire::schema`).
pub fn wire_schema() -> Result<(), CliError> {
    let doc = serde_json::to_string_pretty(&quad_wire::schema::schema())
        .map_err(|e| CliError::Failed(format!("wire-schema: {e}")))?;
    say!("{doc}");
    Ok(())
}
