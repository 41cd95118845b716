//! Two runs compared with their noise known: for each
//! histogram, p50/p99/p99.9 of both runs and their ratios, and a 95 %
//! interval for the ratio of the medians from a bootstrap over the
//! intervals of the two `latency.hlog` files (each run's intervals drawn
//! with replacement, pooled, the median of the pool taken; the ratio of the
//! two medians, `resamples` times). The verdict is `slower` (or `faster`)
//! only when the whole interval lies beyond the tolerance.
//!
//! What the interval knows is the noise *within* each run (a second of a
//! burst against a quiet second); what it cannot know is a machine that was
//! steadily slower during one whole run. The tolerance is there for that,
//! and `compare-latency` on the same build twice measures it.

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
    /// `new / base` of p50, p99 and p99.9.
    pub ratio_p50: f64,
    /// `new / base` of the p99.
    pub ratio_p99: f64,
    /// `new / base` of the p99.9.
    pub ratio_p999: f64,
    /// The 95 % interval of the p50 ratio (`None` when [`Verdict::Unknown`]).
    pub p50_ratio_95: Option<(f64, f64)>,
    /// Faster, slower, same or unknown, from the p50 interval.
    pub verdict: Verdict,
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

fn compare_one(tag: &str, b: &Side, n: &Side, o: &Options, rng: &mut ChaCha8Rng) -> Compared {
    let (tb, tn) = (tails(b), tails(n));
    let p50_ratio_95 = (tb.intervals >= MIN_INTERVALS && tn.intervals >= MIN_INTERVALS)
        .then(|| bootstrap_p50_ratio(b, n, o.resamples.max(1), rng));
    let verdict = match p50_ratio_95 {
        None => Verdict::Unknown,
        Some((lo, _)) if lo > 1.0 + o.tolerance => Verdict::Slower,
        Some((_, hi)) if hi < 1.0 / (1.0 + o.tolerance) => Verdict::Faster,
        Some(_) => Verdict::Same,
    };
    Compared {
        histogram: tag.to_string(),
        base: tb,
        new: tn,
        ratio_p50: ratio(tn.p50_ns, tb.p50_ns),
        ratio_p99: ratio(tn.p99_ns, tb.p99_ns),
        ratio_p999: ratio(tn.p999_ns, tb.p999_ns),
        p50_ratio_95,
        verdict,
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
        s.push_str(&format!(
            "| {} | {} / {} / {} | {} / {} / {} | {:.3} / {:.3} / {:.3} | {ci} | {} |\n",
            r.histogram,
            us(r.base.p50_ns),
            us(r.base.p99_ns),
            us(r.base.p999_ns),
            us(r.new.p50_ns),
            us(r.new.p99_ns),
            us(r.new.p999_ns),
            r.ratio_p50,
            r.ratio_p99,
            r.ratio_p999,
            r.verdict.name()
        ));
    }
    s
}

/// Histograms whose whole p50-ratio interval is above `1 + threshold`.
pub fn regressions(rows: &[Compared], threshold: f64) -> Vec<&Compared> {
    rows.iter()
        .filter(|r| matches!(r.p50_ratio_95, Some((lo, _)) if lo > 1.0 + threshold))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `k` intervals of `per` values around `center_ns` (a spread of +-20 %),
    /// one interval in five a burst (1.5 times as long).
    fn run(k: usize, per: u64, center_ns: u64, seed: u64) -> Intervals {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let hs = (0..k)
            .map(|_| {
                let mut h = Histogram::new_with_bounds(1, 60_000_000_000, 2).expect("bounds");
                let burst = rng.random_bool(0.2); // one interval in five is noisy
                for _ in 0..per {
                    let f: f64 = rng.random_range(0.8..1.2) * if burst { 1.5 } else { 1.0 };
                    h.record((center_ns as f64 * f) as u64).expect("in range");
                }
                h
            })
            .collect();
        let mut by_tag = BTreeMap::new();
        by_tag.insert("tick.end_to_end".to_string(), hs);
        Intervals { by_tag }
    }

    #[test]
    fn the_same_distribution_reads_same_and_a_slower_one_slower() {
        let o = Options::default();
        let a = run(20, 500, 25_000, 1);
        let b = run(20, 500, 25_000, 2);
        let r = &compare(std::slice::from_ref(&a), std::slice::from_ref(&b), &o)[0];
        assert_eq!(r.verdict, Verdict::Same, "{r:?}");
        let (lo, hi) = r.p50_ratio_95.expect("an interval");
        assert!(lo < 1.0 && hi > 1.0, "{lo} {hi}");
        // 50 us more on 25 us: three times as long.
        let slow = run(20, 500, 75_000, 3);
        let r = &compare(std::slice::from_ref(&a), std::slice::from_ref(&slow), &o)[0];
        assert_eq!(r.verdict, Verdict::Slower, "{r:?}");
        assert!((r.ratio_p50 - 3.0).abs() < 0.2, "{r:?}");
        assert_eq!(regressions(std::slice::from_ref(r), 0.5).len(), 1);
        assert!(
            regressions(std::slice::from_ref(r), 3.0).is_empty(),
            "within the threshold"
        );
        let r = &compare(std::slice::from_ref(&slow), std::slice::from_ref(&a), &o)[0];
        assert_eq!(r.verdict, Verdict::Faster, "{r:?}");
    }

    #[test]
    fn a_difference_within_the_tolerance_is_same() {
        let o = Options::default();
        let a = run(30, 2000, 25_000, 4);
        let b = run(30, 2000, 26_000, 5); // 4 % slower
        let r = &compare(std::slice::from_ref(&a), std::slice::from_ref(&b), &o)[0];
        assert_eq!(r.verdict, Verdict::Same, "{r:?}");
        // With no tolerance a 10 % shift is seen through the bursts.
        let strict = Options {
            tolerance: 0.0,
            ..o
        };
        let r = &compare(
            std::slice::from_ref(&a),
            &[run(30, 2000, 27_500, 6)],
            &strict,
        )[0];
        assert_eq!(r.verdict, Verdict::Slower, "{r:?}");
    }

    #[test]
    fn repeats_bring_the_noise_between_runs_into_the_interval() {
        let o = Options::default();
        // Runs of one build that settle 40 % apart (seen with one-core hops).
        let (a1, a2) = (run(20, 500, 25_000, 1), run(20, 500, 35_000, 2));
        let (b1, b2) = (run(20, 500, 35_000, 3), run(20, 500, 25_000, 4));
        // One run a side: the within-run interval is narrow, the verdict wrong.
        assert_eq!(
            compare(std::slice::from_ref(&a1), std::slice::from_ref(&b1), &o)[0].verdict,
            Verdict::Slower
        );
        // Two repeats a side: the interval knows the spread.
        let r = &compare(&[a1.clone(), a2.clone()], &[b1, b2], &o)[0];
        assert_eq!(r.verdict, Verdict::Same, "{r:?}");
        assert_eq!(r.base.repeats, 2);
        let slow = [run(20, 500, 80_000, 5), run(20, 500, 90_000, 6)];
        let r = &compare(&[a1, a2], &slow, &o)[0];
        assert_eq!(r.verdict, Verdict::Slower, "{r:?}");
    }

    #[test]
    fn too_few_intervals_are_unknown_not_same() {
        let o = Options::default();
        let r = &compare(&[run(3, 500, 25_000, 1)], &[run(20, 500, 75_000, 2)], &o)[0];
        assert_eq!(r.verdict, Verdict::Unknown);
        assert!(regressions(std::slice::from_ref(r), 0.0).is_empty());
        assert!(markdown(std::slice::from_ref(r), &o).contains("3 and 20 intervals"));
    }

    #[test]
    fn the_interval_is_reproducible_and_the_median_weighted() {
        let o = Options::default();
        let (a, b) = (run(10, 100, 10_000, 7), run(10, 100, 20_000, 8));
        assert_eq!(
            compare(std::slice::from_ref(&a), std::slice::from_ref(&b), &o),
            compare(std::slice::from_ref(&a), std::slice::from_ref(&b), &o)
        );
        assert_eq!(weighted_median(&[1, 2, 3], &[1, 1, 5]), 3);
        assert_eq!(weighted_median(&[1, 2, 3], &[5, 1, 1]), 1);
        assert_eq!(weighted_median(&[1, 2, 3], &[1, 1, 0]), 1);
    }
}
