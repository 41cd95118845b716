//! The sweep's figures, per scenario, drawn with the project's panels
//! (PNG and SVG): the distribution (empirical CDF) of the RMS position
//! error and of the settling time per controller, and the success rate
//! against each numeric drawn parameter (ten equal-width bins).

use std::path::{Path, PathBuf};

use quad_flight::config::Scenario;
use quad_flight::metrics::Task;
use quad_sweep::row::RunRow;
use quad_sweep::spec::Spec;
use quad_sweep::summary::task;

use crate::draw::{write_figure, Panel, Series};
use crate::{PlotError, PALETTE};

/// Empirical CDF points of `vals` as fractions of `n` runs (so a law that
/// diverged or never settled in some runs ends below 1).
fn ecdf(mut vals: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    vals.retain(|v| v.is_finite());
    vals.sort_by(f64::total_cmp);
    let y = (1..=vals.len())
        .map(|k| k as f64 / n.max(1) as f64)
        .collect();
    (vals, y)
}

fn rows_of<'a>(rows: &'a [RunRow], sc: Scenario, name: &str) -> Vec<&'a RunRow> {
    rows.iter()
        .filter(|r| r.scenario == sc && r.controller_name == name)
        .collect()
}

fn cdf_panel(
    spec: &Spec,
    rows: &[RunRow],
    sc: Scenario,
    metric: &str,
    log: bool,
    desc: &str,
) -> Panel {
    let series = spec
        .variants
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mine = rows_of(rows, sc, &v.name);
            let vals = mine
                .iter()
                .filter(|r| !r.failed)
                .filter_map(|r| r.metric(metric))
                .map(|x| if log { x.max(1e-12).log10() } else { x })
                .collect();
            let (x, y) = ecdf(vals, mine.len());
            Series::line(v.name.clone(), &x, &y, PALETTE[i % PALETTE.len()])
        })
        .collect();
    Panel::new(
        format!("scenario {}: {desc}", sc.name()),
        if log {
            format!("log10 {desc}")
        } else {
            desc.to_string()
        },
        "fraction of runs",
        series,
    )
    .legend(plotters::prelude::SeriesLabelPosition::LowerRight)
}

/// Success rate of each controller against parameter `pi`, in ten bins.
fn success_panel(spec: &Spec, rows: &[RunRow], sc: Scenario, pi: usize) -> Panel {
    let p = &spec.params[pi];
    let val = |r: &RunRow| {
        r.params[pi]
            .as_float()
            .or(r.params[pi].as_integer().map(|i| i as f64))
    };
    let all: Vec<f64> = rows.iter().filter_map(val).collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let bins = 10usize;
    let w = ((hi - lo) / bins as f64).max(1e-300);
    let series = spec
        .variants
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut n = vec![0usize; bins];
            let mut ok = vec![0usize; bins];
            for r in rows_of(rows, sc, &v.name) {
                if let Some(x) = val(r) {
                    let b = (((x - lo) / w) as usize).min(bins - 1);
                    n[b] += 1;
                    ok[b] += usize::from(r.success);
                }
            }
            let (mut xs, mut ys) = (Vec::new(), Vec::new());
            for b in 0..bins {
                if n[b] > 0 {
                    xs.push(lo + (b as f64 + 0.5) * w);
                    ys.push(100.0 * ok[b] as f64 / n[b] as f64);
                }
            }
            Series::line(v.name.clone(), &xs, &ys, PALETTE[i % PALETTE.len()])
        })
        .collect();
    let what = if p.relative { " (factor)" } else { "" };
    Panel::new(
        format!("scenario {}: success rate against {}", sc.name(), p.name),
        format!("{}{what}", p.name),
        "success [%]",
        series,
    )
    .legend(plotters::prelude::SeriesLabelPosition::LowerLeft)
    .x_margin(0.02)
}

/// Write every figure into `dir`; returns the files.
pub fn write(dir: &Path, spec: &Spec, rows: &[RunRow]) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
        what: "creating",
        path: dir.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    for &sc in &spec.scenarios {
        let n = sc.name();
        let mut dist = vec![cdf_panel(
            spec,
            rows,
            sc,
            quad_sweep::row::POS_RMS,
            true,
            "RMS position error [m]",
        )];
        if task(sc) == Task::Regulation {
            dist.push(cdf_panel(
                spec,
                rows,
                sc,
                quad_sweep::row::SETTLING,
                false,
                "settling 2% roll and pitch [s]",
            ));
        }
        files.extend(write_figure(
            dir,
            &format!("{n}-distributions"),
            &format!(
                "Scenario {n}: distributions over {} runs per controller",
                spec.runs
            ),
            &dist,
        )?);
        let panels: Vec<Panel> = (0..spec.params.len())
            .filter(|&i| spec.params[i].is_numeric())
            .map(|i| success_panel(spec, rows, sc, i))
            .collect();
        if !panels.is_empty() {
            files.extend(write_figure(
                dir,
                &format!("{n}-success"),
                &format!("Scenario {n}: success rate against each drawn parameter"),
                &panels,
            )?);
        }
    }
    Ok(files)
}
