//! `orchestrator check-latency RUN_DIR... --budget FILE.toml [--junit FILE.xml]`:
//! a run's latency against a budget (exit 0 when every line holds, 1
//! naming each breach). Several folders are repeats of one configuration:
//! each line is judged on its best repeat, so that a noisy neighbour's burst
//! in one of them does not fail the gate. The checking is
//! `quad_latency::budget`.

use std::path::PathBuf;

use quad_latency::budget::{self, Budget, RunFigures};
use quad_latency::shape::{self, RunShape};

use crate::error::CliError;
use crate::say;

#[derive(Debug, clap::Args)]
pub struct CheckLatencyArgs {
    /// Results folders written by `launch` (each holding latency.json); more
    /// than one are repeats of the same run, and each line is judged on its
    /// best repeat.
    #[arg(required = true, num_args = 1..)]
    pub run_dirs: Vec<PathBuf>,
    /// The budget file (TOML, `[[budget]]` lines; see budgets/latency.toml).
    #[arg(long)]
    pub budget: PathBuf,
    /// Also write the results as JUnit XML here (one test case per budget line).
    #[arg(long)]
    pub junit: Option<PathBuf>,
    /// Check only the lines relative to the run's floor (what holds on any machine).
    #[arg(long)]
    pub relative_only: bool,
    /// Take repeats that flew different shapes (placement, wait, event,
    /// mode, rate, scenario, controller or machine).
    #[arg(long)]
    pub allow_different_shape: bool,
}

/// The runs' shapes must agree ([`quad_latency::shape`]): a usage error
/// naming every difference, unless `allow`; then the differences, to be said.
pub fn same_shape<'a>(
    dirs: impl Iterator<Item = &'a PathBuf>,
    allow: bool,
) -> Result<Vec<String>, CliError> {
    let runs = dirs
        .map(|d| RunShape::load(d).map(|s| (d.clone(), s)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let m = shape::mismatches(&runs);
    if m.is_empty() || allow {
        return Ok(m);
    }
    Err(CliError::Usage(format!(
        "the runs flew different shapes, so their latency is not comparable: {} \
         (pin them with --placement and --wait, or pass --allow-different-shape)",
        m.join("; ")
    )))
}

pub fn check_latency(a: &CheckLatencyArgs) -> Result<(), CliError> {
    let mut b = Budget::load(&a.budget)?;
    let shapes = same_shape(a.run_dirs.iter(), a.allow_different_shape)?;
    if !shapes.is_empty() {
        say!(
            "note: the repeats flew different shapes: {}",
            shapes.join("; ")
        );
    }
    if a.relative_only {
        b.lines.retain(|l| l.is_relative());
    }
    let runs = a
        .run_dirs
        .iter()
        .map(|d| RunFigures::load(&d.join("latency.json")))
        .collect::<Result<Vec<_>, _>>()?;
    let results = budget::check(&b, &runs);
    let table = budget::markdown(&results);
    say!("{table}");
    if let Some(path) = &a.junit {
        let suite = format!("latency budget {}", a.budget.display());
        std::fs::write(path, budget::junit(&results, &suite)).map_err(CliError::write(path))?;
    }
    crate::job_summary::append(&format!(
        "### Latency budget {} on {}\n\n{}{table}",
        a.budget.display(),
        a.run_dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        runs_named(&a.run_dirs, &runs)
    ));
    let breaches: Vec<String> = results.iter().filter_map(|r| r.breach.clone()).collect();
    if breaches.is_empty() {
        say!("all {} budget lines hold", results.len());
        return Ok(());
    }
    Err(CliError::Failed(format!(
        "{} of {} latency budget lines breached: {}",
        breaches.len(),
        results.len(),
        breaches.join("; ")
    )))
}

/// One line per run for the job summary: its folder, its id and its hot
/// swap, if it had one.
fn runs_named(dirs: &[PathBuf], runs: &[RunFigures]) -> String {
    let mut s = String::new();
    for (d, r) in dirs.iter().zip(runs) {
        let id = r.run_id.as_deref().unwrap_or("(no id)");
        s.push_str(&format!("- `{}`: run `{id}`", d.display()));
        if let Some(h) = &r.hot_swap {
            s.push_str(&format!("; {h}"));
        }
        s.push('\n');
    }
    s.push('\n');
    s
}
