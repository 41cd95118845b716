//! `orchestrator compare-latency BASE_DIR NEW_DIR [--fail-on-regression PCT]`:
//! two runs' latency side by side, each histogram's median ratio with a
//! 95 % bootstrap interval over the intervals of the two `latency.hlog`
//! files, and a verdict. Either side may be repeats of one run, comma
//! separated (`a1,a2,a3 b1,b2,b3`): the interval then also knows how far
//! runs of one build differ. The statistics are `quad_latency::compare`.

use std::path::PathBuf;

use quad_latency::compare::{self, Intervals, Options, Verdict};

use crate::error::CliError;
use crate::say;

#[derive(Debug, clap::Args)]
pub struct CompareLatencyArgs {
    /// The baseline: a results folder written by `launch` (holding
    /// latency.hlog), or repeats of one run, comma separated.
    #[arg(value_delimiter = ',', num_args = 1, required = true)]
    pub base_dir: Vec<PathBuf>,
    /// The run compared with it (or its repeats, comma separated).
    #[arg(value_delimiter = ',', num_args = 1, required = true)]
    pub new_dir: Vec<PathBuf>,
    /// Exit 1 when a histogram's whole 95 % interval of the median ratio is
    /// above 1 + PCT/100 (e.g. 20: at least 20 % slower, beyond the noise).
    #[arg(long, value_name = "PCT")]
    pub fail_on_regression: Option<f64>,
    /// A median ratio whose interval reaches within this many percent of 1 is `same` [%].
    #[arg(long, value_name = "PCT", default_value_t = 10.0)]
    pub tolerance: f64,
    /// Only these histograms (repeatable), e.g. `--histogram tick.end_to_end`.
    #[arg(long = "histogram")]
    pub histograms: Vec<String>,
    /// The histograms whose verdict decides the exit code (repeatable;
    /// default `tick.end_to_end`); the others are diagnostics.
    #[arg(long = "gate", value_name = "HISTOGRAM")]
    pub gates: Vec<String>,
    /// Compare runs that flew different shapes (placement, wait, event,
    /// mode, rate, scenario, controller or machine); the verdict says so.
    #[arg(long)]
    pub allow_different_shape: bool,
    /// Also write the comparison as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn percent(name: &str, v: f64) -> Result<f64, CliError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v / 100.0)
    } else {
        Err(CliError::Usage(format!(
            "{name} must be a percentage of at least 0, got {v}"
        )))
    }
}

pub fn compare_latency(a: &CompareLatencyArgs) -> Result<(), CliError> {
    let o = Options {
        tolerance: percent("--tolerance", a.tolerance)?,
        ..Options::default()
    };
    let threshold = a
        .fail_on_regression
        .map(|v| percent("--fail-on-regression", v))
        .transpose()?;
    let gates = if a.gates.is_empty() {
        vec![quad_latency::Metric::EndToEnd.name().to_string()]
    } else {
        a.gates.clone()
    };
    for h in a.histograms.iter().chain(&gates) {
        if !quad_latency::Metric::ALL.iter().any(|m| m.name() == h) {
            return Err(CliError::Usage(format!(
                "--histogram {h}: no such histogram (see latency.json's `histograms`)"
            )));
        }
    }
    let load = |dirs: &[PathBuf]| {
        dirs.iter()
            .map(|d| Intervals::load(&d.join("latency.hlog")))
            .collect::<Result<Vec<_>, _>>()
    };
    let shapes = super::check_latency::same_shape(
        a.base_dir.iter().chain(&a.new_dir),
        a.allow_different_shape,
    )?;
    let (base, new) = (load(&a.base_dir)?, load(&a.new_dir)?);
    let mut rows = compare::compare(&base, &new, &o);
    compare::gate(&mut rows, &gates);
    if !a.histograms.is_empty() {
        rows.retain(|r| a.histograms.contains(&r.histogram));
    }
    if rows.is_empty() {
        return Err(CliError::Failed(format!(
            "{} and {} have no histogram in common",
            names(&a.base_dir),
            names(&a.new_dir)
        )));
    }
    let table = compare::markdown(&rows, &o);
    let headline = headline(&rows, base.len(), new.len(), &shapes);
    say!("{table}");
    say!("{headline}");
    crate::job_summary::append(&format!(
        "### Latency of {} against {}\n\n{table}\n{}\n",
        names(&a.new_dir),
        names(&a.base_dir),
        headline
    ));
    if let Some(path) = &a.json {
        let text =
            serde_json::to_string_pretty(&rows).map_err(|e| CliError::Failed(e.to_string()))?;
        std::fs::write(path, text).map_err(CliError::write(path))?;
    }
    judge(&rows, threshold)
}

/// Warn of the histograms without an interval; with a threshold, fail on
/// the histograms whose whole interval lies above it.
fn judge(rows: &[compare::Compared], threshold: Option<f64>) -> Result<(), CliError> {
    let unknown = rows
        .iter()
        .filter(|r| r.verdict == Verdict::Unknown)
        .count();
    if unknown > 0 {
        eprintln!(
            "warning: {unknown} histogram(s) with verdict unknown (see the table's reasons); unknown never fails the gate"
        );
    }
    let Some(t) = threshold else {
        return Ok(());
    };
    let worse = compare::regressions(rows, t);
    if worse.is_empty() {
        say!("no regression beyond {:.0} %", t * 100.0);
        return Ok(());
    }
    Err(CliError::Failed(format!(
        "{} histogram(s) slower by more than {:.0} % beyond the noise: {}",
        worse.len(),
        t * 100.0,
        worse
            .iter()
            .map(|r| {
                let (lo, hi) = r.p50_ratio_95.unwrap_or((r.ratio_p50, r.ratio_p50));
                format!(
                    "{} p50 x{:.2} (95 % interval {lo:.2}-{hi:.2})",
                    r.histogram, r.ratio_p50
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    )))
}

fn names(dirs: &[PathBuf]) -> String {
    dirs.iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// The verdict on the gated histograms, what the interval knows, and
/// whether the shapes differed: the line the exit code agrees with.
fn headline(
    rows: &[compare::Compared],
    base_runs: usize,
    new_runs: usize,
    shapes: &[String],
) -> String {
    let gated: Vec<String> = rows
        .iter()
        .filter(|r| r.gated)
        .map(|r| match (&r.reason, r.p50_ratio_95) {
            (Some(why), _) => format!("{}: unknown ({why})", r.histogram),
            (None, Some((lo, hi))) => format!(
                "{}: {} (p50 x{:.3}, 95 % interval {lo:.3}-{hi:.3})",
                r.histogram,
                r.verdict.name(),
                r.ratio_p50
            ),
            (None, None) => format!("{}: unknown", r.histogram),
        })
        .collect();
    let verdict = if gated.is_empty() {
        "no gated histogram in both runs".to_string()
    } else {
        gated.join("; ")
    };
    let knows = if base_runs > 1 && new_runs > 1 {
        format!("{base_runs} and {new_runs} repeats: the interval knows the noise within and between runs")
    } else {
        "one run on a side: the noise between runs is unknown, so no verdict (give repeats, comma \
         separated, or gate on `orchestrator cost`)"
            .to_string()
    };
    let shape = if shapes.is_empty() {
        String::new()
    } else {
        format!(
            "; DIFFERENT SHAPES (--allow-different-shape): {}",
            shapes.join(", ")
        )
    };
    format!("verdict: {verdict}; {knows}{shape}")
}
