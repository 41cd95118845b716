//! The flight figures, each built from typed rows ([`Row`]) by one function
//! shared by `sim`, `launch`, `plot DIR` and `compare`'s overlays: Fig 5
//! (attitude), Fig 6 (3-D path), Fig 7 (x-y path), Fig 8 (position), the
//! control inputs and the observer error. A figure of one run shows it
//! with its estimate; a figure of several runs overlays them with the first
//! run's reference. The rows are the record's bounded decimated series
//! ([`quad_record::Decimated`]), so a figure costs the same for any
//! flight length.

use std::path::{Path, PathBuf};

use super::PlotError;

use plotters::prelude::{RGBColor, SeriesLabelPosition};
use quad_common::idx;

use super::draw::{write_3d, write_figure, write_xy, Panel, Path3, Series, PALETTE, REF_COLOR};
use super::font::ensure_font;
use quad_flight::Row;

const TIME: &str = "time t [s]";

/// One flown run in a figure.
#[derive(Debug, Clone, Copy)]
pub struct Run<'a> {
    /// Its name in an overlay's legend (`nsmc + smo`).
    pub legend: &'a str,
    /// Its rows (decimated: [`quad_record::Decimated`]).
    pub rows: &'a [Row],
    /// Its lines' colour.
    pub color: RGBColor,
}

impl<'a> Run<'a> {
    /// The only run of a figure.
    pub fn single(rows: &'a [Row]) -> Self {
        Run {
            legend: "flown",
            rows,
            color: PALETTE[0],
        }
    }
}

fn col(rows: &[Row], f: impl Fn(&Row) -> f64) -> Vec<f64> {
    rows.iter().map(f).collect()
}

fn time(rows: &[Row]) -> Vec<f64> {
    col(rows, |r| r.t_s)
}

/// Legend of run `i`: `single` when it is the figure's only run.
fn name(runs: &[Run], i: usize, single: String) -> String {
    if runs.len() == 1 {
        single
    } else {
        runs[i].legend.to_string()
    }
}

/// Fig 5: roll and pitch against time with the desired angles (eq 20); one
/// run also shows its estimate.
pub fn fig5_attitude(
    dir: &Path,
    stem: &str,
    title: &str,
    runs: &[Run],
) -> Result<Vec<PathBuf>, PlotError> {
    let Some(first) = runs.first() else {
        return Ok(Vec::new());
    };
    let mut panels = Vec::new();
    for (a, sym) in [(0, "roll φ"), (1, "pitch θ")] {
        let k = [idx::PHI, idx::THETA][a];
        let mut series: Vec<Series> = Vec::new();
        for (i, r) in runs.iter().enumerate() {
            series.push(Series::line(
                name(runs, i, format!("{sym} (true)")),
                &time(r.rows),
                &col(r.rows, |w| w.truth[k].to_degrees()),
                r.color,
            ));
        }
        if let [only] = runs {
            series.push(Series::line(
                format!("{sym} estimate"),
                &time(only.rows),
                &col(only.rows, |w| w.est.angles[a].to_degrees()),
                PALETTE[3],
            ));
        }
        series.push(Series::reference(
            format!("{sym} desired"),
            &time(first.rows),
            &col(first.rows, |w| w.cmd.angle_ref[a].to_degrees()),
        ));
        panels.push(Panel::new(sym, TIME, format!("{sym} [deg]"), series));
    }
    write_figure(dir, stem, title, &panels)
}

/// Fig 6: the 3-D path with the reference and its shadow on the floor (one run).
pub fn fig6_path3d(
    dir: &Path,
    stem: &str,
    title: &str,
    rows: &[Row],
) -> Result<Vec<PathBuf>, PlotError> {
    let (x, y, z) = (
        col(rows, |r| r.truth[idx::X]),
        col(rows, |r| r.truth[idx::Y]),
        col(rows, |r| r.truth[idx::Z]),
    );
    let [xr, yr, zr] = std::array::from_fn(|a| col(rows, |r| r.reference.pos[a]));
    let zmin = z
        .iter()
        .chain(&zr)
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let floor = vec![zmin; z.len()];
    let paths = [
        Path3::from_cols(
            "flown, projected on the floor",
            &x,
            &y,
            &floor,
            RGBColor(190, 190, 190),
            false,
        ),
        Path3::from_cols("reference", &xr, &yr, &zr, REF_COLOR, true),
        Path3::from_cols("flown", &x, &y, &z, PALETTE[0], false),
    ];
    write_3d(dir, stem, title, &paths)
}

/// Fig 7: the x-y path with the first run's reference.
pub fn fig7_xy(
    dir: &Path,
    stem: &str,
    title: &str,
    runs: &[Run],
) -> Result<Vec<PathBuf>, PlotError> {
    let Some(first) = runs.first() else {
        return Ok(Vec::new());
    };
    let mut series = vec![Series::reference(
        "reference",
        &col(first.rows, |w| w.reference.pos[0]),
        &col(first.rows, |w| w.reference.pos[1]),
    )];
    for (i, r) in runs.iter().enumerate() {
        series.push(Series::line(
            name(runs, i, "flown".into()),
            &col(r.rows, |w| w.truth[idx::X]),
            &col(r.rows, |w| w.truth[idx::Y]),
            r.color,
        ));
    }
    let p = Panel::new("x-y path", "x [m]", "y [m]", series)
        .legend(SeriesLabelPosition::LowerRight)
        .x_margin(0.05);
    write_xy(dir, stem, title, &p)
}

/// Fig 8: x, y, z against time with the first run's reference.
pub fn fig8_position(
    dir: &Path,
    stem: &str,
    title: &str,
    runs: &[Run],
) -> Result<Vec<PathBuf>, PlotError> {
    let Some(first) = runs.first() else {
        return Ok(Vec::new());
    };
    let mut panels = Vec::new();
    for (c, k, a) in [("x", idx::X, 0), ("y", idx::Y, 1), ("z", idx::Z, 2)] {
        let mut series: Vec<Series> = runs
            .iter()
            .enumerate()
            .map(|(i, r)| {
                Series::line(
                    name(runs, i, format!("{c} (true)")),
                    &time(r.rows),
                    &col(r.rows, |w| w.truth[k]),
                    r.color,
                )
            })
            .collect();
        series.push(Series::reference(
            format!("{c} reference"),
            &time(first.rows),
            &col(first.rows, |w| w.reference.pos[a]),
        ));
        panels.push(
            Panel::new(c, TIME, format!("{c} [m]"), series).legend(SeriesLabelPosition::LowerRight),
        );
    }
    write_figure(dir, stem, title, &panels)
}

/// The control inputs `inputs` (0 = u1 .. 3 = u4), one panel each, every run
/// in each (drawn in the order given: the last on top).
pub fn controls(
    dir: &Path,
    stem: &str,
    title: &str,
    runs: &[Run],
    inputs: &[usize],
) -> Result<Vec<PathBuf>, PlotError> {
    const WHAT: [(&str, &str); 4] = [
        ("u1", "roll thrust"),
        ("u2", "pitch thrust"),
        ("u3", "yaw input"),
        ("u4", "total thrust"),
    ];
    let mut panels = Vec::new();
    for &u in inputs.iter().filter(|&&u| u < 4) {
        let (sym, what) = WHAT[u];
        let series = runs
            .iter()
            .enumerate()
            .map(|(i, r)| {
                // One run: each input in its own colour, as the paper's figures.
                let color = if runs.len() == 1 { PALETTE[u] } else { r.color };
                Series::line(
                    name(runs, i, sym.into()),
                    &time(r.rows),
                    &col(r.rows, |w| w.cmd.u[u]),
                    color,
                )
            })
            .collect();
        panels.push(Panel::new(
            format!("{sym}: {what}"),
            TIME,
            format!("{sym} [N]"),
            series,
        ));
    }
    write_figure(dir, stem, title, &panels)
}

/// The observer's estimation error of the angles and rates (one run).
pub fn observer_error(
    dir: &Path,
    stem: &str,
    title: &str,
    rows: &[Row],
) -> Result<Vec<PathBuf>, PlotError> {
    let t = time(rows);
    let mut ang = Vec::new();
    let mut rate = Vec::new();
    for (a, sym) in ["φ", "θ", "ψ"].iter().enumerate() {
        let (ka, kr) = (2 * a, 2 * a + 1);
        ang.push(Series::line(
            format!("{sym} estimate − true"),
            &t,
            &col(rows, |w| (w.est.angles[a] - w.truth[ka]).to_degrees()),
            PALETTE[a],
        ));
        rate.push(Series::line(
            format!("d{sym}/dt estimate − true"),
            &t,
            &col(rows, |w| (w.est.rates[a] - w.truth[kr]).to_degrees()),
            PALETTE[a],
        ));
    }
    let panels = [
        Panel::new("angle estimation error", TIME, "estimate − true [deg]", ang),
        Panel::new(
            "rate estimation error",
            TIME,
            "estimate − true [deg/s]",
            rate,
        ),
    ];
    write_figure(dir, stem, title, &panels)
}

/// Draw the flight figures of one run into `dir`: `fig5_attitude`,
/// `fig6_path3d`, `fig7_xy`, `fig8_position`, `controls`, `observer_error`
/// (each `.png` and `.svg`); `label` ends every title. Returns the files.
pub fn write_flight_plots(
    dir: &Path,
    label: &str,
    rows: &[Row],
) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font()?;
    if rows.is_empty() {
        return Err(PlotError::Empty);
    }
    let one = [Run::single(rows)];
    let mut files = fig5_attitude(
        dir,
        "fig5_attitude",
        &format!("Attitude (Fig 5){label}"),
        &one,
    )?;
    files.extend(fig6_path3d(
        dir,
        "fig6_path3d",
        &format!("3-D path (Fig 6){label}"),
        rows,
    )?);
    files.extend(fig7_xy(
        dir,
        "fig7_xy",
        &format!("x-y path (Fig 7){label}"),
        &one,
    )?);
    files.extend(fig8_position(
        dir,
        "fig8_position",
        &format!("Position (Fig 8){label}"),
        &one,
    )?);
    files.extend(controls(
        dir,
        "controls",
        &format!("Control inputs{label}"),
        &one,
        &[0, 1, 2, 3],
    )?);
    files.extend(observer_error(
        dir,
        "observer_error",
        &format!("Observer estimation error{label}"),
        rows,
    )?);
    Ok(files)
}
