//! The latency figures of a pipeline run from its `latency.hlog` (an
//! HdrHistogram V2 interval log, read with the hdrhistogram crate's own
//! interval-log reader and deserializer): the percentile distribution of
//! every histogram and the tick start jitter over time.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::PlotError;

use hdrhistogram::Histogram;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{err, write_both, write_figure, Backend, DrawFail, Panel, Series, PALETTE};

pub use quad_latency::hlog::{for_each_interval, LoggedInterval};

/// Tick start jitter of one logged interval \[µs\].
#[derive(Debug, Clone, Copy)]
pub struct JitterInterval {
    /// Start relative to the log's first interval \[s\].
    pub start_s: f64,
    /// The median start jitter \[µs\].
    pub p50_us: f64,
    /// Its 99th percentile \[µs\].
    pub p99_us: f64,
    /// Its largest value \[µs\].
    pub max_us: f64,
}

/// What the latency figures need of a log, gathered in one pass.
#[derive(Debug, Clone)]
pub struct HlogSummary {
    /// The total histogram of every tag, in chain order (known tags first).
    pub totals: Vec<(String, Histogram<u64>)>,
    /// `tick.start_jitter` per interval (real-time runs), in log order.
    pub start_jitter: Vec<JitterInterval>,
}

/// Read `path` interval by interval into an [`HlogSummary`].
pub fn summarize(path: &Path) -> Result<HlogSummary, PlotError> {
    let mut m: BTreeMap<String, Histogram<u64>> = BTreeMap::new();
    let mut jitter = Vec::new();
    let mut t0 = f64::INFINITY;
    let jitter_tag = quad_latency::Metric::StartJitter.name();
    for_each_interval(path, &mut |i| {
        t0 = t0.min(i.start_s);
        if i.tag == jitter_tag && !i.hist.is_empty() {
            let us = |v: u64| v as f64 / 1000.0;
            jitter.push(JitterInterval {
                start_s: i.start_s,
                p50_us: us(i.hist.value_at_quantile(0.5)),
                p99_us: us(i.hist.value_at_quantile(0.99)),
                max_us: us(i.hist.max()),
            });
        }
        match m.get_mut(&i.tag) {
            Some(h) => {
                let _ = h.add(&i.hist);
            }
            None => {
                let mut h = i.hist;
                h.auto(true);
                m.insert(i.tag, h);
            }
        }
    })?;
    for j in &mut jitter {
        j.start_s -= t0;
    }
    let order = |t: &str| {
        quad_latency::Metric::ALL
            .iter()
            .position(|m| m.name() == t)
            .unwrap_or(usize::MAX)
    };
    let mut totals: Vec<(String, Histogram<u64>)> = m.into_iter().collect();
    totals.sort_by_key(|(t, _)| (order(t), t.clone()));
    Ok(HlogSummary {
        totals,
        start_jitter: jitter,
    })
}

/// x of quantile `q` in the percentile plot: `log10(1 / (1 - q))`.
fn pct_x(q: f64) -> f64 {
    (1.0 / (1.0 - q)).log10()
}

fn pct_label(x: f64) -> String {
    let p = 100.0 * (1.0 - 10f64.powf(-x));
    if p < 99.0 {
        format!("{p:.0}%")
    } else {
        let digits = (x.round() as usize).saturating_sub(2);
        format!("{p:.digits$}%")
    }
}

/// The percentile axis: linear in `log10(1/(1-q))` from 0 to `max`, ticks at 50 %, 90 %, 99 %, ...
struct PercentileAxis {
    max: f64,
}

impl Ranged for PercentileAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        limit.0 + ((limit.1 - limit.0) as f64 * (v / self.max)).round() as i32
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.max_num_points() == 0 {
            return Vec::new();
        }
        std::iter::once(2f64.log10())
            .chain((1..=self.max as usize).map(|d| d as f64))
            .collect()
    }
    fn range(&self) -> std::ops::Range<f64> {
        0.0..self.max
    }
}

/// Percentile lines, one per histogram: `(tag, [(x, latency [µs])])` with x
/// on the [`PercentileAxis`]; its `x_max` and the y range with a margin.
#[allow(clippy::type_complexity)]
fn percentile_lines(
    hists: &[(String, Histogram<u64>)],
) -> (f64, Vec<(String, Vec<(f64, f64)>)>, (f64, f64)) {
    let max_count = hists
        .iter()
        .map(|(_, h)| h.len())
        .max()
        .unwrap_or(1)
        .max(10);
    let x_max = (max_count as f64).log10().ceil().clamp(2.0, 6.0);
    let mut lines: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (tag, h) in hists {
        let mut pts = Vec::new();
        for v in h.iter_quantiles(5) {
            let q = v.quantile_iterated_to();
            let x = pct_x(q);
            if q < 1.0 && x <= x_max {
                pts.push((
                    x,
                    h.highest_equivalent(v.value_iterated_to()) as f64 / 1000.0,
                ));
            }
        }
        pts.push((
            x_max
                .min(pct_x(1.0 - 1.0 / h.len().max(1) as f64).max(pts.last().map_or(0.0, |p| p.0))),
            h.max() as f64 / 1000.0,
        ));
        lines.push((tag.clone(), pts));
    }
    let (lo, hi) = lines
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .filter(|v| *v > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = if lo.is_finite() {
        (lo * 0.8, hi * 1.25)
    } else {
        (0.01, 1.0)
    };
    (x_max, lines, (lo, hi))
}

fn draw_percentiles<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    hists: &[(String, Histogram<u64>)],
) -> Result<(), DrawFail>
where
    DB::ErrorType: 'static,
{
    let e = err(title);
    root.fill(&WHITE).map_err(&e)?;
    let (x_max, lines, (lo, hi)) = percentile_lines(hists);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(PercentileAxis { max: x_max }, (lo..hi).log_scale())
        .map_err(&e)?;
    let fx = |x: &f64| pct_label(*x);
    let fy = |y: &f64| {
        if *y >= 10.0 {
            format!("{y:.0}")
        } else if *y >= 1.0 {
            format!("{y:.1}")
        } else {
            format!("{y:.2}")
        }
    };
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency [µs]")
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(&e)?;
    for (i, (tag, pts)) in lines.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        let style = if i >= PALETTE.len() {
            c.stroke_width(1)
        } else {
            c.stroke_width(2)
        };
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), style))
            .map_err(&e)?
            .label(tag.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(120, 120, 120))
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

/// Draw the latency figures of `dir/latency.hlog` into `dir`:
/// `latency_percentiles` and, when the log has `tick.start_jitter`,
/// `jitter_over_time` (each `.png` and `.svg`). No log: nothing, `Ok(vec![])`.
pub fn write_latency_plots(dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let path = dir.join("latency.hlog");
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let HlogSummary {
        totals: hists,
        start_jitter: jit,
    } = summarize(&path)?;
    if hists.is_empty() {
        return Ok(Vec::new());
    }
    let mut files = Vec::new();
    let title = "Latency percentile distribution";
    files.extend(write_both(
        dir,
        "latency_percentiles",
        (1100, 750),
        &|b| match b {
            Backend::Png(a) => draw_percentiles(a, title, &hists),
            Backend::Svg(a) => draw_percentiles(a, title, &hists),
        },
    )?);
    if !jit.is_empty() {
        let line = |name: &str, f: fn(&JitterInterval) -> f64, color| Series {
            name: name.into(),
            pts: jit.iter().map(|j| (j.start_s, f(j))).collect(),
            color,
            dashed: false,
        };
        let panel = Panel::new(
            "tick start jitter per interval of the log",
            "run time [s] (interval start)",
            "start jitter [µs]",
            vec![
                line("p50", |j| j.p50_us, PALETTE[0]),
                line("p99", |j| j.p99_us, PALETTE[3]),
                line("max", |j| j.max_us, PALETTE[1]),
            ],
        );
        files.extend(write_figure(
            dir,
            "jitter_over_time",
            "Tick start jitter over time",
            std::slice::from_ref(&panel),
        )?);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_labels() {
        assert_eq!(pct_label(2f64.log10()), "50%");
        assert_eq!(pct_label(1.0), "90%");
        assert_eq!(pct_label(2.0), "99%");
        assert_eq!(pct_label(3.0), "99.9%");
        assert_eq!(pct_label(4.0), "99.99%");
    }
}
