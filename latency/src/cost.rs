//! The exact tier of the latency gate: instructions per tick, counted under
//! callgrind, of each stage's compute and of its own transport work.
//!
//! Time on a shared machine moves with the neighbours; the instructions a
//! deterministic lockstep flight executes do not. `orchestrator cost` flies
//! a short lockstep run with blocking waits, each stage process under
//! `valgrind --tool=callgrind`, and reads each process's inclusive counts
//! of a few functions by name ([`LINES`]). What depends on timing (how
//! often an empty queue was polled before the sample came, how much of a
//! subscriber's queue the sender found to reclaim) is kept apart: those
//! lines are reported, never gated. The gated lines, each stage's compute,
//! are the same to the instruction for the same build and inputs.
//!
//! This module is the pure part: reading a callgrind profile's inclusive
//! counts, building the per-tick lines, and comparing two reports.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The version of `cost.json`'s layout.
pub const COST_VERSION: u32 = 1;

/// One line of the cost report: which process, which functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineSpec {
    /// The line's name, e.g. `compute.plant`.
    pub name: &'static str,
    /// The stage process whose counts it reads.
    pub process: &'static str,
    /// Functions (demangled names as callgrind prints them) whose inclusive
    /// counts are added up.
    pub functions: &'static [&'static str],
    /// Whether `compare-cost` judges it (its count does not depend on timing).
    pub gated: bool,
}

/// The stage's own computation: the never-inlined wrappers around a
/// stage's `step` and `apply_command` in `quad_wire::stage::serve`.
const COMPUTE: &[&str] = &[
    "quad_wire::stage::serve::compute",
    "quad_wire::stage::serve::compute_command",
];
/// Loaning, stamping and sending a sample, and notifying its listener.
/// Not gated: iceoryx2's delivery (`send_sample`) does more or less work
/// depending on how far each subscriber has drained its queue, which is
/// timing (a few percent between runs of one build).
const SEND: &[&str] = &["quad_wire::transport::ports::Outbox<T>::send"];
/// Taking samples: includes the polls of an empty queue, whose number
/// depends on timing.
const RECEIVE: &[&str] = &["quad_wire::transport::ports::Inbox<T>::try_recv"];

/// Every line of `cost.json`, in report order.
pub const LINES: &[LineSpec] = &[
    line("compute.plant", "plant", COMPUTE, true),
    line("compute.estimator", "estimator", COMPUTE, true),
    line("compute.controller", "controller", COMPUTE, true),
    line("send.plant", "plant", SEND, false),
    line("send.estimator", "estimator", SEND, false),
    line("send.controller", "controller", SEND, false),
    line("receive.plant", "plant", RECEIVE, false),
    line("receive.estimator", "estimator", RECEIVE, false),
    line("receive.controller", "controller", RECEIVE, false),
];

const fn line(
    name: &'static str,
    process: &'static str,
    functions: &'static [&'static str],
    gated: bool,
) -> LineSpec {
    LineSpec {
        name,
        process,
        functions,
        gated,
    }
}

/// Why a cost report could not be made or compared.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CostError {
    /// A process's profile lacks a function a line needs (renamed or inlined).
    #[error("{line}: no function {function} in the {process} profile (renamed or inlined?)")]
    MissingFunction {
        /// The line, e.g. `compute.plant`.
        line: String,
        /// The process profiled.
        process: String,
        /// The function looked for.
        function: String,
    },
    /// No profile of a process the lines need.
    #[error("no callgrind profile of the {0} process")]
    MissingProcess(String),
    /// The run completed no tick.
    #[error("the profiled run completed no tick")]
    NoTicks,
    /// Two reports of different flights (like is compared with like only).
    #[error("the two cost reports flew different runs: {0}")]
    DifferentRuns(String),
    /// A report of another layout version.
    #[error("cost.json version {found}, this build reads version {COST_VERSION}")]
    Version {
        /// The version found.
        found: u32,
    },
}

/// Inclusive instruction counts by function name, read from a callgrind
/// profile (`callgrind.out` format, name compression included): a
/// function's own cost lines plus the inclusive cost of every call it
/// makes (but calls to itself), summed over the functions that share a
/// demangled name (the instances of a generic).
pub fn inclusive_counts(profile: &str) -> BTreeMap<String, u64> {
    let mut names: BTreeMap<String, String> = BTreeMap::new();
    let mut positions = 1;
    let mut current: Option<String> = None;
    let mut callee: Option<String> = None;
    let mut after_calls = false;
    let mut out = BTreeMap::new();
    for l in profile.lines() {
        if let Some(v) = l.strip_prefix("positions:") {
            positions = v.split_whitespace().count().max(1);
        } else if let Some(v) = l.strip_prefix("fn=") {
            current = Some(resolve(v, &mut names));
        } else if let Some(v) = l.strip_prefix("cfn=") {
            callee = Some(resolve(v, &mut names));
        } else if l.starts_with("calls=") {
            after_calls = true;
        } else if l.starts_with(|c: char| c.is_ascii_digit() || "+-*".contains(c)) {
            let cost = l
                .split_whitespace()
                .nth(positions)
                .and_then(|c| c.parse::<u64>().ok())
                .unwrap_or(0);
            if let Some(f) = &current {
                let recursive = after_calls && callee.as_ref().is_none_or(|c| c == f);
                if !recursive {
                    *out.entry(f.clone()).or_insert(0) += cost;
                }
            }
            if after_calls {
                after_calls = false;
                callee = None;
            }
        }
    }
    out
}

/// A compressed name: `(id) name` defines `id`, `(id)` uses it.
fn resolve(v: &str, names: &mut BTreeMap<String, String>) -> String {
    let v = v.trim();
    match v.strip_prefix('(').and_then(|r| r.split_once(')')) {
        Some((id, rest)) if rest.trim().is_empty() => names.get(id).cloned().unwrap_or_default(),
        Some((id, rest)) => {
            let name = rest.trim().to_string();
            names.insert(id.to_string(), name.clone());
            name
        }
        None => v.to_string(),
    }
}

/// One line of a cost report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CostLine {
    /// E.g. `compute.plant`.
    pub name: String,
    /// Whether `compare-cost` judges it.
    pub gated: bool,
    /// Instructions over the whole run.
    pub instructions: u64,
    /// Instructions per completed tick.
    pub per_tick: f64,
}

/// `cost.json`: what was flown and its lines.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CostReport {
    /// [`COST_VERSION`].
    pub version: u32,
    /// The build that flew (`orchestrator --version` and its id).
    pub build: String,
    /// Scenario, controller, observer and integrator, as `launch` names them.
    pub flight: BTreeMap<String, String>,
    /// Ticks completed.
    pub ticks: u64,
    /// `valgrind --version`.
    pub valgrind: String,
    /// The command that flew it.
    pub command: String,
    /// The lines, in [`LINES`] order.
    pub lines: Vec<CostLine>,
}

/// The lines of [`LINES`] from each process's inclusive counts.
pub fn lines(
    ticks: u64,
    by_process: &BTreeMap<String, BTreeMap<String, u64>>,
) -> Result<Vec<CostLine>, CostError> {
    if ticks == 0 {
        return Err(CostError::NoTicks);
    }
    LINES
        .iter()
        .map(|spec| {
            let counts = by_process
                .get(spec.process)
                .ok_or_else(|| CostError::MissingProcess(spec.process.to_string()))?;
            let mut instructions = 0;
            for f in spec.functions {
                match counts.get(*f) {
                    Some(n) => instructions += n,
                    // `compute_command` runs only in the stages that wait for commands.
                    None if *f == COMPUTE[1] => {}
                    None => {
                        return Err(CostError::MissingFunction {
                            line: spec.name.to_string(),
                            process: spec.process.to_string(),
                            function: f.to_string(),
                        })
                    }
                }
            }
            Ok(CostLine {
                name: spec.name.to_string(),
                gated: spec.gated,
                instructions,
                per_tick: instructions as f64 / ticks as f64,
            })
        })
        .collect()
}

/// The verdict on one line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CostVerdict {
    /// More instructions a tick than the threshold allows.
    Slower,
    /// Fewer by more than the threshold.
    Faster,
    /// Within the threshold.
    Same,
    /// Not judged (its count depends on timing).
    Diagnostic,
}

impl CostVerdict {
    /// The word printed.
    pub fn name(self) -> &'static str {
        match self {
            CostVerdict::Slower => "slower",
            CostVerdict::Faster => "faster",
            CostVerdict::Same => "same",
            CostVerdict::Diagnostic => "not gated",
        }
    }
}

/// One line of two reports, compared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CostCompared {
    /// The line's name.
    pub name: String,
    /// Instructions a tick of the base and of the new build.
    pub base_per_tick: f64,
    /// See `base_per_tick`.
    pub new_per_tick: f64,
    /// `new / base`.
    pub ratio: f64,
    /// The verdict.
    pub verdict: CostVerdict,
}

/// Compare two reports line by line; `threshold` is a fraction (0.01: 1 %).
/// Refuses reports of different flights or of a line missing on one side.
pub fn compare(
    base: &CostReport,
    new: &CostReport,
    threshold: f64,
) -> Result<Vec<CostCompared>, CostError> {
    for r in [base, new] {
        if r.version != COST_VERSION {
            return Err(CostError::Version { found: r.version });
        }
    }
    if base.flight != new.flight {
        return Err(CostError::DifferentRuns(format!(
            "{:?} against {:?}",
            base.flight, new.flight
        )));
    }
    base.lines
        .iter()
        .map(|b| {
            let n = new.lines.iter().find(|n| n.name == b.name).ok_or_else(|| {
                CostError::DifferentRuns(format!("{} is missing from the new report", b.name))
            })?;
            let ratio = match (b.per_tick, n.per_tick) {
                (b, n) if b > 0.0 => n / b,
                (_, n) if n > 0.0 => f64::INFINITY,
                _ => 1.0,
            };
            let verdict = match () {
                _ if !(b.gated && n.gated) => CostVerdict::Diagnostic,
                _ if ratio > 1.0 + threshold => CostVerdict::Slower,
                _ if ratio < 1.0 / (1.0 + threshold) => CostVerdict::Faster,
                _ => CostVerdict::Same,
            };
            Ok(CostCompared {
                name: b.name.clone(),
                base_per_tick: b.per_tick,
                new_per_tick: n.per_tick,
                ratio,
                verdict,
            })
        })
        .collect()
}

/// The comparison as a markdown table (the job summary's and the terminal's).
pub fn markdown(rows: &[CostCompared], threshold: f64) -> String {
    let mut s = format!(
        "| line | base [instructions/tick] | new [instructions/tick] | ratio | verdict (threshold {:.2} %) |\n|---|---:|---:|---:|---|\n",
        threshold * 100.0
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {:.1} | {:.1} | {:.4} | {} |\n",
            r.name,
            r.base_per_tick,
            r.new_per_tick,
            r.ratio,
            r.verdict.name()
        ));
    }
    s
}

/// The gated lines as JUnit XML: one test case a line, failed when slower.
pub fn junit(rows: &[CostCompared], suite: &str) -> String {
    let gated: Vec<&CostCompared> = rows
        .iter()
        .filter(|r| r.verdict != CostVerdict::Diagnostic)
        .collect();
    let failures = gated
        .iter()
        .filter(|r| r.verdict == CostVerdict::Slower)
        .count();
    let mut x = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n<testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\">\n",
        crate::budget::xml_escape(suite),
        gated.len()
    );
    for r in gated {
        x.push_str(&format!(
            "<testcase classname=\"{}\" name=\"{}\">",
            crate::budget::xml_escape(suite),
            crate::budget::xml_escape(&r.name)
        ));
        if r.verdict == CostVerdict::Slower {
            x.push_str(&format!(
                "<failure message=\"{:.1} instructions a tick against {:.1} (x{:.4})\"/>",
                r.new_per_tick, r.base_per_tick, r.ratio
            ));
        }
        x.push_str("</testcase>\n");
    }
    x.push_str("</testsuite>\n</testsuites>\n");
    x
}

#[cfg(test)]
mod tests;
