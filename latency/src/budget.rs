//! Latency budgets: limits per histogram and percentile,
//! either absolute \[us\] or relative to the run's own floor (the raw hop it
//! measured before its first tick, `floor.raw_hop_p50_ns` in
//! `latency.json`), checked against a run's `latency.json`. A relative
//! limit holds on a machine twice as slow as the one it was written on.
//!
//! ```toml
//! [[budget]]
//! histogram = "tick.end_to_end"
//! percentile = "p50"
//! max_floor = 12.0     # at most 12 raw hops
//!
//! [[budget]]
//! histogram = "hop.plant_to_estimator"
//! percentile = "p99"
//! max_us = 500.0
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Summary;

/// A budget file or a run's report that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BudgetError {
    /// A budget file or report that cannot be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A budget file that is not TOML of `[[budget]]` lines.
    #[error("budget file {}: {}", path.display(), one_line(&source.to_string()))]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's error.
        #[source]
        source: toml::de::Error,
    },
    /// A budget line refused.
    #[error("budget file {}: budget {index} ({histogram} {percentile}): {what}", path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// The line, counted from 1.
        index: usize,
        /// Its histogram.
        histogram: String,
        /// Its percentile.
        percentile: String,
        /// What is wrong with it.
        what: &'static str,
    },
    /// A `latency.json` without what a budget needs.
    #[error("{}: not a latency report: {source}", path.display())]
    Report {
        /// The file.
        path: PathBuf,
        /// serde's error.
        #[source]
        source: serde_json::Error,
    },
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Which figure of a histogram a line limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
pub enum Percentile {
    /// The median.
    #[serde(rename = "p50")]
    P50,
    /// The 90th percentile.
    #[serde(rename = "p90")]
    P90,
    /// The 99th percentile.
    #[serde(rename = "p99")]
    P99,
    /// The 99.9th percentile.
    #[serde(rename = "p99.9")]
    P999,
    /// The largest value.
    #[serde(rename = "max")]
    Max,
}

impl Percentile {
    /// As budget files write it (`p50`, `p99.9`, `max`).
    pub fn name(self) -> &'static str {
        match self {
            Percentile::P50 => "p50",
            Percentile::P90 => "p90",
            Percentile::P99 => "p99",
            Percentile::P999 => "p99.9",
            Percentile::Max => "max",
        }
    }

    fn of(self, s: &Summary) -> u64 {
        match self {
            Percentile::P50 => s.p50_ns,
            Percentile::P90 => s.p90_ns,
            Percentile::P99 => s.p99_ns,
            Percentile::P999 => s.p999_ns,
            Percentile::Max => s.max_ns,
        }
    }
}

/// One line of a budget file, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLine {
    histogram: String,
    percentile: Percentile,
    max_us: Option<f64>,
    max_floor: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBudget {
    budget: Vec<RawLine>,
}

/// A line's limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// At most this many microseconds.
    AbsoluteUs(f64),
    /// At most this many times the run's floor.
    Floors(f64),
}

/// One validated budget line.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// The histogram limited, by [`crate::Metric::name`].
    pub histogram: String,
    /// Its figure limited.
    pub percentile: Percentile,
    /// The limit.
    pub limit: Limit,
}

impl Line {
    /// `tick.end_to_end p50 <= 12 floors`.
    pub fn name(&self) -> String {
        let limit = match self.limit {
            Limit::AbsoluteUs(us) => format!("{us} us"),
            Limit::Floors(f) => format!("{f} x floor"),
        };
        format!("{} {} <= {limit}", self.histogram, self.percentile.name())
    }

    /// Whether the limit is relative to the run's floor (holds on any machine).
    pub fn is_relative(&self) -> bool {
        matches!(self.limit, Limit::Floors(_))
    }
}

/// A budget file: its lines in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Budget {
    /// The lines, in file order.
    pub lines: Vec<Line>,
}

impl Budget {
    /// Read and validate the budget file `path`.
    pub fn load(path: &Path) -> Result<Budget, BudgetError> {
        let text = std::fs::read_to_string(path).map_err(|source| BudgetError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Budget::parse(&text, path)
    }

    /// Parse and validate (`path` only names the file in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Budget, BudgetError> {
        let raw: RawBudget = toml::from_str(text).map_err(|source| BudgetError::Parse {
            path: path.to_path_buf(),
            source,
        })?;
        let lines = raw
            .budget
            .into_iter()
            .enumerate()
            .map(|(i, l)| {
                let refuse = |what| BudgetError::Line {
                    path: path.to_path_buf(),
                    index: i + 1,
                    histogram: l.histogram.clone(),
                    percentile: l.percentile.name().into(),
                    what,
                };
                let limit = match (l.max_us, l.max_floor) {
                    (Some(us), None) => Limit::AbsoluteUs(us),
                    (None, Some(f)) => Limit::Floors(f),
                    _ => return Err(refuse("needs exactly one of max_us and max_floor")),
                };
                let (Limit::AbsoluteUs(v) | Limit::Floors(v)) = limit;
                if !(v.is_finite() && v > 0.0) {
                    return Err(refuse("the limit must be a positive number"));
                }
                if !crate::Metric::ALL.iter().any(|m| m.name() == l.histogram) {
                    return Err(refuse(
                        "no such histogram (see latency.json's `histograms`)",
                    ));
                }
                Ok(Line {
                    histogram: l.histogram.clone(),
                    percentile: l.percentile,
                    limit,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Budget { lines })
    }
}

/// What a budget is checked against: a run's histograms and floor, and
/// what names the run in the results (its id, its hot swap).
#[derive(Debug, Clone, Default, Deserialize)]
pub struct RunFigures {
    /// Each histogram's summary, by [`crate::Metric::name`].
    pub histograms: BTreeMap<String, Summary>,
    /// The run's floor, for the lines relative to it.
    #[serde(default)]
    pub floor: Option<FloorFigure>,
    /// The run's id (16 hex digits).
    #[serde(default)]
    pub run_id: Option<String>,
    /// The run's hot swap, if it had one.
    #[serde(default)]
    pub hot_swap: Option<crate::HotSwap>,
}

/// The part of `latency.json`'s `floor` a relative budget uses.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct FloorFigure {
    /// The raw one-hop ping-pong median \[ns\] (bounded by the fastest hop of the run).
    pub raw_hop_p50_ns: u64,
}

impl RunFigures {
    /// The figures of a run's `latency.json`.
    pub fn load(path: &Path) -> Result<RunFigures, BudgetError> {
        let text = std::fs::read_to_string(path).map_err(|source| BudgetError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|source| BudgetError::Report {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// How one line fared.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// The line.
    pub line: Line,
    /// The limit \[ns\] in the judged repeat, when it could be computed.
    pub limit_ns: Option<f64>,
    /// The judged repeat's value \[ns\], when it has the histogram.
    pub value_ns: Option<u64>,
    /// `None`: held; otherwise why not.
    pub breach: Option<String>,
    /// How many repeats were checked, and in how many the line held.
    pub repeats: usize,
    /// In how many of `repeats` it held.
    pub held_in: usize,
}

/// Check every line of `budget` against `runs`, repeats of the same
/// configuration (one or more). A noisy machine only ever adds latency, so
/// a line is judged on its best repeat (the lowest value against its limit):
/// it is breached only when it breaks in every repeat, which is what a
/// regression of the pipeline does, and a neighbour's burst does not.
pub fn check(budget: &Budget, runs: &[RunFigures]) -> Vec<Checked> {
    budget
        .lines
        .iter()
        .map(|l| {
            let all: Vec<Checked> = runs.iter().map(|r| check_line(l, r)).collect();
            let held_in = all.iter().filter(|c| c.breach.is_none()).count();
            let ratio = |c: &Checked| match (c.value_ns, c.limit_ns) {
                (Some(v), Some(lim)) if lim > 0.0 => v as f64 / lim,
                _ => f64::INFINITY,
            };
            let best = all
                .into_iter()
                .min_by(|a, b| ratio(a).total_cmp(&ratio(b)))
                .unwrap_or_else(|| Checked {
                    line: l.clone(),
                    limit_ns: None,
                    value_ns: None,
                    breach: Some("no run to check".into()),
                    repeats: 0,
                    held_in: 0,
                });
            let breach = best.breach.map(|b| match runs.len() {
                0 | 1 => b,
                n => format!("{b} (the best of {n} repeats)"),
            });
            Checked {
                breach,
                repeats: runs.len(),
                held_in,
                ..best
            }
        })
        .collect()
}

/// One line against one run.
fn check_line(l: &Line, run: &RunFigures) -> Checked {
    let value_ns = run.histograms.get(&l.histogram).map(|s| l.percentile.of(s));
    let limit_ns = match l.limit {
        Limit::AbsoluteUs(us) => Some(us * 1000.0),
        Limit::Floors(f) => run.floor.map(|fl| f * fl.raw_hop_p50_ns as f64),
    };
    let breach = match (value_ns, limit_ns) {
        (None, _) => Some(format!("the run has no histogram {}", l.histogram)),
        (_, None) => Some("the run measured no floor (pipeline.floor_ms = 0?)".into()),
        (Some(v), Some(lim)) if v as f64 > lim => Some(format!(
            "{} {} = {:.2} us > {:.2} us{}",
            l.histogram,
            l.percentile.name(),
            v as f64 / 1000.0,
            lim / 1000.0,
            match (l.limit, run.floor) {
                (Limit::Floors(f), Some(fl)) => format!(
                    " ({f} x floor {:.2} us; {:.1} x floor)",
                    fl.raw_hop_p50_ns as f64 / 1000.0,
                    v as f64 / fl.raw_hop_p50_ns.max(1) as f64
                ),
                _ => String::new(),
            }
        )),
        _ => None,
    };
    Checked {
        line: l.clone(),
        limit_ns,
        value_ns,
        breach,
        repeats: 1,
        held_in: 0,
    }
}

/// The results as a markdown table (for stdout and a CI job summary).
pub fn markdown(results: &[Checked]) -> String {
    let mut s =
        String::from("| budget | value [us] | limit [us] | result |\n|---|---:|---:|---|\n");
    for r in results {
        let us = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.2}", v / 1000.0));
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            r.line.name(),
            us(r.value_ns.map(|v| v as f64)),
            us(r.limit_ns),
            match (&r.breach, r.repeats) {
                (None, 0 | 1) => "held".to_string(),
                (None, n) if r.held_in == n => format!("held in all {n} repeats"),
                (None, n) => format!(
                    "held in {} of {n} repeats (the others were slower: a noisy machine)",
                    r.held_in
                ),
                (Some(b), _) => format!("BREACHED: {b}"),
            }
        ));
    }
    s
}

pub(crate) fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// The results as a JUnit XML report: one test case per budget line.
pub fn junit(results: &[Checked], suite: &str) -> String {
    let failures = results.iter().filter(|r| r.breach.is_some()).count();
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\" errors=\"0\" skipped=\"0\">\n",
        xml_escape(suite),
        results.len()
    );
    for r in results {
        s.push_str(&format!(
            "    <testcase classname=\"latency.budget\" name=\"{}\"",
            xml_escape(&r.line.name())
        ));
        match &r.breach {
            None if r.repeats > 1 => s.push_str(&format!(
                ">\n      <system-out>held in {} of {} repeats</system-out>\n    </testcase>\n",
                r.held_in, r.repeats
            )),
            None => s.push_str("/>\n"),
            Some(b) => s.push_str(&format!(
                ">\n      <failure message=\"{}\" type=\"budget\">{}</failure>\n    </testcase>\n",
                xml_escape(b),
                xml_escape(b)
            )),
        }
    }
    s.push_str("  </testsuite>\n</testsuites>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(p50_ns: u64, p99_ns: u64) -> Summary {
        Summary {
            count: 100,
            min_ns: 1,
            p50_ns,
            p90_ns: p50_ns,
            p99_ns,
            p999_ns: p99_ns,
            max_ns: p99_ns,
            mean_ns: p50_ns as f64,
            stdev_ns: 0.0,
        }
    }

    const FILE: &str = r#"
[[budget]]
histogram = "tick.end_to_end"
percentile = "p50"
max_floor = 10.0

[[budget]]
histogram = "hop.plant_to_estimator"
percentile = "p99.9"
max_us = 50
"#;

    fn run(e2e_p50: u64, hop_p99: u64, floor: Option<u64>) -> RunFigures {
        let mut histograms = BTreeMap::new();
        histograms.insert("tick.end_to_end".into(), summary(e2e_p50, e2e_p50 * 3));
        histograms.insert("hop.plant_to_estimator".into(), summary(1000, hop_p99));
        RunFigures {
            histograms,
            floor: floor.map(|f| FloorFigure { raw_hop_p50_ns: f }),
            ..RunFigures::default()
        }
    }

    #[test]
    fn a_relative_line_holds_on_a_machine_twice_as_slow() {
        let b = Budget::parse(FILE, Path::new("b.toml")).expect("parses");
        assert_eq!(b.lines.len(), 2);
        assert!(b.lines[0].is_relative());
        let fast = check(&b, &[run(20_000, 40_000, Some(2_500))]);
        assert!(fast.iter().all(|r| r.breach.is_none()), "{fast:?}");
        // Everything twice as slow: the relative line holds, the absolute one breaks.
        let slow = check(&b, &[run(40_000, 80_000, Some(5_000))]);
        assert_eq!(slow[0].breach, None);
        let why = slow[1].breach.as_deref().expect("breached");
        assert!(why.contains("80.00 us > 50.00 us"), "{why}");
        // A slower run on the same floor breaks the relative line.
        let worse = check(&b, &[run(26_000, 40_000, Some(2_500))]);
        let why = worse[0].breach.as_deref().expect("breached");
        assert!(why.contains("10.4 x floor"), "{why}");
    }

    #[test]
    fn missing_figures_are_breaches_not_passes() {
        let b = Budget::parse(FILE, Path::new("b.toml")).expect("parses");
        let r = check(&b, &[run(20_000, 40_000, None)]);
        assert!(r[0]
            .breach
            .as_deref()
            .expect("no floor")
            .contains("no floor"));
        let r = check(&b, &[RunFigures::default()]);
        assert!(r.iter().all(|c| c.breach.is_some()));
    }

    #[test]
    fn bad_lines_are_refused_with_their_number() {
        for (text, what) in [
            ("[[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p50\"\n", "exactly one"),
            ("[[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p50\"\nmax_us = 1\nmax_floor = 2\n", "exactly one"),
            ("[[budget]]\nhistogram = \"tick.e2e\"\npercentile = \"p50\"\nmax_us = 1\n", "no such histogram"),
            ("[[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p50\"\nmax_us = -1\n", "positive"),
            ("[[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p42\"\nmax_us = 1\n", "p42"),
            ("[[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p50\"\nmax_ns = 1\n", "max_ns"),
        ] {
            let e = Budget::parse(text, Path::new("b.toml")).expect_err(text).to_string();
            assert!(e.contains(what), "{text}: {e}");
        }
    }

    #[test]
    fn a_line_breaks_only_when_every_repeat_breaks_it() {
        let b = Budget::parse(FILE, Path::new("b.toml")).expect("parses");
        let quiet = run(20_000, 40_000, Some(2_500));
        let noisy = run(90_000, 40_000, Some(2_500)); // 36 floors: a burst
        let r = check(&b, &[noisy.clone(), quiet.clone(), noisy.clone()]);
        assert_eq!(r[0].breach, None, "{r:?}");
        assert_eq!((r[0].repeats, r[0].held_in), (3, 1));
        assert_eq!(r[0].value_ns, Some(20_000), "judged on the best repeat");
        assert!(markdown(&r).contains("held in 1 of 3 repeats"));
        // A regression breaks every repeat, and the best one is named.
        let slow = run(30_000, 40_000, Some(2_500));
        let r = check(&b, &[noisy.clone(), slow, noisy]);
        let why = r[0].breach.as_deref().expect("breached in all");
        assert!(
            why.contains("30.00 us > 25.00 us") && why.contains("best of 3"),
            "{why}"
        );
        assert_eq!(r[0].held_in, 0);
        // A repeat with a larger floor is judged against its own floor.
        let slower_machine = run(45_000, 40_000, Some(5_000));
        let r = check(&b, &[run(30_000, 40_000, Some(2_500)), slower_machine]);
        assert_eq!(r[0].breach, None, "{r:?}");
        assert_eq!(r[0].value_ns, Some(45_000));
    }

    #[test]
    fn junit_has_one_case_per_line_and_escapes() {
        let b = Budget::parse(FILE, Path::new("b.toml")).expect("parses");
        let x = junit(&check(&b, &[run(20_000, 80_000, Some(2_500))]), "a<b");
        assert_eq!(x.matches("<testcase ").count(), 2);
        assert_eq!(x.matches("<failure ").count(), 1);
        assert!(x.contains("name=\"a&lt;b\" tests=\"2\" failures=\"1\""));
    }
}
