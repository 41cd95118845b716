//! Two runs compared with their noise known: for each
//! histogram, p50/p99/p99.9 of both runs and their ratios, and a 95 %
//! interval for the ratio of the medians from a bootstrap over the
//! intervals of the two `latency.hlog` files (each run's intervals drawn
//! with replacement, pooled, the median of the pool taken; the ratio of the
//! two medians, `resamples` times). The verdict is `slower` (or `faster`)
//! only when the whole interval lies beyond the tolerance.
//!
//! The resampling is over blocks, never single ticks (consecutive ticks are
//! not independent): the repeats of a side, then each drawn repeat's
//! intervals. With one run a side the noise *between* runs of one build is
//! unknown (the intervals of one run all sit on the same machine state), so
//! the verdict is [`Verdict::Unknown`] with that reason, whatever the
//! interval: give repeats, or gate on the instruction counts
//! ([`crate::cost`]), which one run measures exactly. No interval is
//! narrower than the histograms' resolution at the medians, and a tail
//! percentile is compared only when both sides recorded enough values for it.

use std::collections::BTreeMap;
use std::path::Path;

use hdrhistogram::Histogram;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::hlog::{for_each_interval, HlogError};

/// A run's interval log, by histogram: its intervals in log order.
#[derive(Debug, Clone, Default)]
pub struct Intervals {
    /// Each histogram's intervals, by its tag in the log.
    pub by_tag: BTreeMap<String, Vec<Histogram<u64>>>,
}

impl Intervals {
    /// Read a run's `latency.hlog`.
    pub fn load(path: &Path) -> Result<Intervals, HlogError> {
        let mut by_tag: BTreeMap<String, Vec<Histogram<u64>>> = BTreeMap::new();
        for_each_interval(path, &mut |i| {
            if !i.hist.is_empty() {
                by_tag.entry(i.tag).or_default().push(i.hist);
            }
        })?;
        Ok(Intervals { by_tag })
    }
}

/// The verdict on one histogram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The whole interval of the median ratio is below `1 / (1 + tolerance)`.
    Faster,
    /// The whole interval is above `1 + tolerance`.
    Slower,
    /// The interval reaches into the tolerance: no difference shown.
    Same,
    /// Too few intervals in one of the runs to resample.
    Unknown,
}

impl Verdict {
    /// As the report writes it (`faster`, `slower`, `same`, `unknown`).
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Faster => "faster",
            Verdict::Slower => "slower",
            Verdict::Same => "same",
            Verdict::Unknown => "unknown",
        }
    }
}

/// p50, p99 and p99.9 of one run's histogram \[ns\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tails {
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Values recorded; the fewest intervals of a repeat; the repeats.
    pub count: u64,
    /// The fewest intervals of a repeat.
    pub intervals: usize,
    /// The repeats (runs) merged.
    pub repeats: usize,
}

/// One histogram of the two runs, compared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Compared {
    /// The histogram, by its tag.
    pub histogram: String,
    /// The base run (or repeats).
    pub base: Tails,
    /// The new run (or repeats).
    pub new: Tails,
    /// `new / base` of p50, p99 and p99.9; a tail's ratio is `None` when a
    /// side recorded fewer than [`min_samples`] values for it.
    pub ratio_p50: f64,
    /// See `ratio_p50`.
    pub ratio_p99: Option<f64>,
    /// See `ratio_p50`.
    pub ratio_p999: Option<f64>,
    /// The 95 % interval of the p50 ratio (`None` with too few intervals).
    pub p50_ratio_95: Option<(f64, f64)>,
    /// The verdict on the median.
    pub verdict: Verdict,
    /// Why the verdict is [`Verdict::Unknown`], if it is.
    pub reason: Option<String>,
    /// Whether this histogram is gated (its verdict decides the exit code).
    pub gated: bool,
}

/// How to compare.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// A difference smaller than this fraction is `same` (0.10: 10 %).
    pub tolerance: f64,
    /// Bootstrap resamples.
    pub resamples: usize,
    /// Seed of the resampling (the same inputs give the same interval).
    pub seed: u64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            tolerance: 0.10,
            resamples: 2000,
            seed: 1,
        }
    }
}

/// Fewest intervals per run the bootstrap resamples.
pub const MIN_INTERVALS: usize = 5;

/// Fewest repeats a side for a verdict: with one run a side the noise
/// between runs of one build is unknown.
pub const MIN_REPEATS: usize = 2;

/// Fewest values a side must hold to compare quantile `q`: ten beyond it
/// (1 000 for p99, 10 000 for p99.9; the median needs 20).
pub fn min_samples(q: f64) -> u64 {
    (10.0 / (1.0 - q).min(q)).ceil() as u64
}

/// One histogram's intervals in each repeat of one side.
type Side<'a> = Vec<&'a [Histogram<u64>]>;

/// Compare every histogram present in every run of both sides. Each side
/// is one run or several repeats of it; with repeats, a resample first
/// draws the repeats (with replacement), then each drawn repeat's
/// intervals, so the interval also knows the noise *between* runs.
pub fn compare(base: &[Intervals], new: &[Intervals], o: &Options) -> Vec<Compared> {
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let Some(first) = base.first() else {
        return Vec::new();
    };
    first
        .by_tag
        .keys()
        .filter_map(|tag| Some((tag, side_of(base, tag)?, side_of(new, tag)?)))
        .map(|(tag, b, n)| compare_one(tag, &b, &n, o, &mut rng))
        .collect()
}

/// One histogram's intervals in every run of a side (`None` if a run lacks it).
fn side_of<'a>(runs: &'a [Intervals], tag: &str) -> Option<Side<'a>> {
    runs.iter()
        .map(|r| r.by_tag.get(tag).map(Vec::as_slice))
        .collect::<Option<Vec<_>>>()
        .filter(|v| !v.is_empty())
}

fn merged(side: &Side) -> Histogram<u64> {
    let mut all = side[0][0].clone();
    for h in side.iter().flat_map(|r| r.iter()).skip(1) {
        // The intervals of the logs share their bounds: adding cannot fail.
        let _ = all.add(h);
    }
    all
}

fn tails(side: &Side) -> Tails {
    let m = merged(side);
    Tails {
        p50_ns: m.value_at_quantile(0.5),
        p99_ns: m.value_at_quantile(0.99),
        p999_ns: m.value_at_quantile(0.999),
        count: m.len(),
        intervals: side.iter().map(|r| r.len()).min().unwrap_or(0),
        repeats: side.len(),
    }
}

fn ratio(new: u64, base: u64) -> f64 {
    new as f64 / base.max(1) as f64
}

/// The relative resolution of `h` at `v`: the width of the bucket holding
/// it over the value (HdrHistogram keeps values to a few significant digits).
fn resolution(h: &Histogram<u64>, v: u64) -> f64 {
    let v = v.max(1);
    (h.highest_equivalent(v) - h.lowest_equivalent(v) + 1) as f64 / v as f64
}

fn compare_one(tag: &str, b: &Side, n: &Side, o: &Options, rng: &mut ChaCha8Rng) -> Compared {
    let (tb, tn) = (tails(b), tails(n));
    let ratio_p50 = ratio(tn.p50_ns, tb.p50_ns);
    let p50_ratio_95 =
        (tb.intervals >= MIN_INTERVALS && tn.intervals >= MIN_INTERVALS).then(|| {
            let (lo, hi) = bootstrap_p50_ratio(b, n, o.resamples.max(1), rng);
            // Never narrower than the two histograms' buckets at the medians.
            let r = resolution(&merged(b), tb.p50_ns) + resolution(&merged(n), tn.p50_ns);
            (lo.min(ratio_p50 / (1.0 + r)), hi.max(ratio_p50 * (1.0 + r)))
        });
    let reason = if p50_ratio_95.is_none() {
        Some(format!(
            "{} and {} intervals in a run ({MIN_INTERVALS} needed)",
            tb.intervals, tn.intervals
        ))
    } else if tb.repeats < MIN_REPEATS || tn.repeats < MIN_REPEATS {
        Some(format!(
            "{} and {} runs: with one run a side the noise between runs of one build is unknown \
             (give {MIN_REPEATS} or more repeats a side, or gate on `orchestrator cost`)",
            tb.repeats, tn.repeats
        ))
    } else if tb.count < min_samples(0.5) || tn.count < min_samples(0.5) {
        Some(format!("too few samples ({} and {})", tb.count, tn.count))
    } else {
        None
    };
    let verdict = match (p50_ratio_95, &reason) {
        (_, Some(_)) | (None, _) => Verdict::Unknown,
        (Some((lo, _)), None) if lo > 1.0 + o.tolerance => Verdict::Slower,
        (Some((_, hi)), None) if hi < 1.0 / (1.0 + o.tolerance) => Verdict::Faster,
        (Some(_), None) => Verdict::Same,
    };
    let tail = |q: f64, new: u64, base: u64| {
        (tb.count >= min_samples(q) && tn.count >= min_samples(q)).then(|| ratio(new, base))
    };
    Compared {
        histogram: tag.to_string(),
        base: tb,
        new: tn,
        ratio_p50,
        ratio_p99: tail(0.99, tn.p99_ns, tb.p99_ns),
        ratio_p999: tail(0.999, tn.p999_ns, tb.p999_ns),
        p50_ratio_95,
        verdict,
        reason,
        gated: false,
    }
}

/// Both sides' intervals as dense count vectors over the values any of them
/// recorded (sorted), so that a resample is a sum of vectors: side, repeat,
/// interval.
struct Dense {
    values: Vec<u64>,
    base: Vec<Vec<Vec<u64>>>,
    new: Vec<Vec<Vec<u64>>>,
}

fn dense(b: &Side, n: &Side) -> Dense {
    let mut values: Vec<u64> = b
        .iter()
        .chain(n)
        .flat_map(|r| r.iter())
        .flat_map(|h| h.iter_recorded().map(|v| v.value_iterated_to()))
        .collect();
    values.sort_unstable();
    values.dedup();
    let vector = |h: &Histogram<u64>| {
        let mut v = vec![0u64; values.len()];
        for r in h.iter_recorded() {
            if let Ok(i) = values.binary_search(&r.value_iterated_to()) {
                v[i] += r.count_at_value();
            }
        }
        v
    };
    let vectors = |side: &Side| -> Vec<Vec<Vec<u64>>> {
        side.iter()
            .map(|r| r.iter().map(vector).collect())
            .collect()
    };
    Dense {
        base: vectors(b),
        new: vectors(n),
        values,
    }
}

/// The median of a pool: as many repeats as there are drawn with
/// replacement, and of each as many intervals as it has.
fn resampled_median(
    values: &[u64],
    repeats: &[Vec<Vec<u64>>],
    pool: &mut [u64],
    rng: &mut ChaCha8Rng,
) -> u64 {
    pool.iter_mut().for_each(|c| *c = 0);
    for _ in 0..repeats.len() {
        let intervals = &repeats[rng.random_range(0..repeats.len())];
        for _ in 0..intervals.len() {
            let pick = &intervals[rng.random_range(0..intervals.len())];
            for (p, c) in pool.iter_mut().zip(pick) {
                *p += c;
            }
        }
    }
    weighted_median(values, pool)
}

/// The value where the running count first reaches half the total.
fn weighted_median(values: &[u64], counts: &[u64]) -> u64 {
    let total: u64 = counts.iter().sum();
    let half = total.div_ceil(2).max(1);
    let mut seen = 0;
    for (v, c) in values.iter().zip(counts) {
        seen += c;
        if seen >= half {
            return *v;
        }
    }
    values.last().copied().unwrap_or(0)
}

/// The 2.5 % and 97.5 % quantiles of the resampled `new / base` p50 ratio.
fn bootstrap_p50_ratio(b: &Side, n: &Side, resamples: usize, rng: &mut ChaCha8Rng) -> (f64, f64) {
    let d = dense(b, n);
    let mut pool = vec![0u64; d.values.len()];
    let mut ratios: Vec<f64> = (0..resamples)
        .map(|_| {
            let mb = resampled_median(&d.values, &d.base, &mut pool, rng);
            let mn = resampled_median(&d.values, &d.new, &mut pool, rng);
            ratio(mn, mb)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let at =
        |q: f64| ratios[((q * (ratios.len() - 1) as f64).round() as usize).min(ratios.len() - 1)];
    (at(0.025), at(0.975))
}

/// The comparison as a markdown table.
pub fn markdown(rows: &[Compared], o: &Options) -> String {
    let us = |ns: u64| format!("{:.2}", ns as f64 / 1000.0);
    let mut s = format!(
        "| histogram | base p50 / p99 / p99.9 [us] | new p50 / p99 / p99.9 [us] | ratio p50 / p99 / p99.9 | p50 ratio, 95 % interval | verdict (tolerance {:.0} %) |\n|---|---|---|---|---|---|\n",
        o.tolerance * 100.0
    );
    for r in rows {
        let ci = match r.p50_ratio_95 {
            Some((lo, hi)) => format!("{lo:.3} - {hi:.3}"),
            None => format!(
                "- ({} and {} intervals; {MIN_INTERVALS} needed)",
                r.base.intervals, r.new.intervals
            ),
        };
        let tail = |t: Option<f64>| t.map_or("too few samples".to_string(), |t| format!("{t:.3}"));
        let verdict = match (&r.reason, r.gated) {
            (Some(why), _) => format!("unknown: {why}"),
            (None, true) => format!("**{}** (gated)", r.verdict.name()),
            (None, false) => r.verdict.name().to_string(),
        };
        s.push_str(&format!(
            "| {} | {} / {} / {} | {} / {} / {} | {:.3} / {} / {} | {ci} | {verdict} |\n",
            r.histogram,
            us(r.base.p50_ns),
            us(r.base.p99_ns),
            us(r.base.p999_ns),
            us(r.new.p50_ns),
            us(r.new.p99_ns),
            us(r.new.p999_ns),
            r.ratio_p50,
            tail(r.ratio_p99),
            tail(r.ratio_p999),
        ));
    }
    s
}

/// Gated histograms whose verdict is known and whose whole p50-ratio
/// interval is above `1 + threshold`.
pub fn regressions(rows: &[Compared], threshold: f64) -> Vec<&Compared> {
    rows.iter()
        .filter(|r| r.gated && r.reason.is_none())
        .filter(|r| matches!(r.p50_ratio_95, Some((lo, _)) if lo > 1.0 + threshold))
        .collect()
}

/// Mark the gated histograms (the others are diagnostics).
pub fn gate(rows: &mut [Compared], gated: &[String]) {
    for r in rows {
        r.gated = gated.contains(&r.histogram);
    }
}

#[cfg(test)]
mod tests;
