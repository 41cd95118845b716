//! `orchestrator compare-cost BASE NEW [--fail-on-regression PCT]`: two
//! `cost.json` files (or the folders `orchestrator cost` wrote them to)
//! line by line. Instruction counts do not move with the machine's
//! neighbours, so one run a side is enough and the threshold can be small.
//! The comparison is `quad_latency::cost`.

use std::path::{Path, PathBuf};

use quad_latency::cost::{self, CostReport, CostVerdict};

use crate::error::CliError;
use crate::say;

/// Compare two `cost` reports line by line (exit 1 when a gated line is slower).
#[derive(Debug, clap::Args)]
pub struct CompareCostArgs {
    /// The baseline's cost.json, or the folder holding it.
    pub base: PathBuf,
    /// The change's cost.json, or the folder holding it.
    pub new: PathBuf,
    /// Exit 1 when a gated line has more than this many percent more
    /// instructions a tick (also the verdict's threshold).
    #[arg(long, value_name = "PCT", default_value_t = 1.0)]
    pub fail_on_regression: f64,
    /// Also write the gated lines as JUnit XML here.
    #[arg(long)]
    pub junit: Option<PathBuf>,
}

/// Compare, print, write the JUnit file and the job summary, judge.
pub fn compare_cost(a: &CompareCostArgs) -> Result<(), CliError> {
    let t = a.fail_on_regression;
    if !(t.is_finite() && t >= 0.0) {
        return Err(CliError::Usage(format!(
            "--fail-on-regression must be a percentage of at least 0, got {t}"
        )));
    }
    let t = t / 100.0;
    let (base, new) = (load(&a.base)?, load(&a.new)?);
    let rows = cost::compare(&base, &new, t).map_err(|e| CliError::Usage(e.to_string()))?;
    let table = cost::markdown(&rows, t);
    say!("{table}");
    if let Some(path) = &a.junit {
        let suite = format!("instruction cost {}", a.new.display());
        std::fs::write(path, cost::junit(&rows, &suite)).map_err(CliError::write(path))?;
    }
    let slower: Vec<String> = rows
        .iter()
        .filter(|r| r.verdict == CostVerdict::Slower)
        .map(|r| format!("{} x{:.4}", r.name, r.ratio))
        .collect();
    let headline = if slower.is_empty() {
        format!("cost: no gated line more than {:.2} % slower", t * 100.0)
    } else {
        format!("cost: slower: {}", slower.join(", "))
    };
    crate::job_summary::append(&format!(
        "### Instructions per tick of {} against {}\n\n{table}\n{headline}\n",
        a.new.display(),
        a.base.display()
    ));
    say!("{headline}");
    if slower.is_empty() {
        Ok(())
    } else {
        Err(CliError::Failed(headline))
    }
}

fn load(p: &Path) -> Result<CostReport, CliError> {
    let path = if p.is_dir() {
        p.join("cost.json")
    } else {
        p.to_path_buf()
    };
    let text = std::fs::read_to_string(&path).map_err(|e| {
        CliError::Usage(format!(
            "{}: {e} (written by `orchestrator cost`)",
            path.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))
}
