//! Plots of a results folder: the paper's flight figures (Figs 5-8, the
//! control inputs, the observer error) from `trajectory.csv`, and the
//! latency figures (percentile distribution of every histogram, start
//! jitter over time) from `latency.hlog`. Every figure is written as PNG
//! and SVG.
//!
//! Text is drawn with a TrueType font loaded at run time (plotters'
//! `ab_glyph` backend, no system font libraries): the first of
//! [`FONT_PATHS`] that exists, or the file named by `QUAD_PLOT_FONT`. On
//! Debian/Ubuntu the package `fonts-dejavu-core` provides the first path.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::OnceLock;

use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
use hdrhistogram::serialization::Deserializer;
use hdrhistogram::Histogram;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::record::{self, Table};

/// `orchestrator plot DIR`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// A folder written by `sim` or `launch`.
    pub dir: PathBuf,
}

/// Draw everything that can be drawn for `a.dir`; print the files written.
pub fn cli(a: &PlotArgs) -> ExitCode {
    let traj = a.dir.join("trajectory.csv");
    if !traj.is_file() {
        eprintln!(
            "error: {} has no trajectory.csv (not a folder written by sim or launch)",
            a.dir.display()
        );
        return ExitCode::from(2);
    }
    let mut files = match write_flight_plots(&a.dir) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    match write_latency_plots(&a.dir) {
        Ok(mut f) => files.append(&mut f),
        Err(e) => {
            for f in &files {
                println!("wrote {}", f.display());
            }
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    }
    for f in &files {
        println!("wrote {}", f.display());
    }
    ExitCode::SUCCESS
}

// ---------------------------------------------------------------------------
// Font

/// Where the font is looked for, in order (after `$QUAD_PLOT_FONT`).
pub const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
];

/// Load and register the font once; the error says what to install.
pub fn ensure_font() -> Result<(), String> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let env = std::env::var("QUAD_PLOT_FONT").ok().filter(|s| !s.is_empty());
        let candidates: Vec<String> = env.iter().cloned().chain(FONT_PATHS.iter().map(|s| s.to_string())).collect();
        for p in &candidates {
            let Ok(bytes) = std::fs::read(p) else { continue };
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            let mut ok = true;
            for family in ["sans-serif", "serif", "monospace"] {
                ok &= plotters::style::register_font(family, FontStyle::Normal, bytes).is_ok();
            }
            if ok {
                return Ok(());
            }
        }
        Err(format!(
            "no usable TrueType font for the plots: install fonts-dejavu-core (apt-get install fonts-dejavu-core) or set QUAD_PLOT_FONT=/path/to/font.ttf; looked at {}",
            candidates.join(", ")
        ))
    })
    .clone()
}

// ---------------------------------------------------------------------------
// Figures: panels of line series, drawn to PNG and SVG

/// Line colours; the reference is black.
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x17, 0xbe, 0xcf),
    RGBColor(0x7f, 0x7f, 0x7f),
    RGBColor(0xbc, 0xbd, 0x22),
];
pub(crate) const REF_COLOR: RGBColor = RGBColor(0, 0, 0);

/// One line of a panel.
#[derive(Debug, Clone)]
pub(crate) struct Series {
    pub name: String,
    pub pts: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
}

impl Series {
    pub fn line(name: impl Into<String>, x: &[f64], y: &[f64], color: RGBColor) -> Self {
        Series {
            name: name.into(),
            pts: decimate(x, y, 3000),
            color,
            dashed: false,
        }
    }
    pub fn reference(name: impl Into<String>, x: &[f64], y: &[f64]) -> Self {
        Series {
            name: name.into(),
            pts: decimate(x, y, 3000),
            color: REF_COLOR,
            dashed: true,
        }
    }
}

/// One chart of a figure.
#[derive(Debug, Clone)]
pub(crate) struct Panel {
    pub title: String,
    pub x_desc: String,
    pub y_desc: String,
    pub series: Vec<Series>,
    /// Where the legend goes.
    pub legend: SeriesLabelPosition,
    /// Margin around the x data, as a fraction of its range (0 for time axes).
    pub x_margin: f64,
}

impl Panel {
    pub fn new(
        title: impl Into<String>,
        x_desc: impl Into<String>,
        y_desc: impl Into<String>,
        series: Vec<Series>,
    ) -> Self {
        Panel {
            title: title.into(),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            series,
            legend: SeriesLabelPosition::UpperRight,
            x_margin: 0.0,
        }
    }
    pub fn legend(mut self, p: SeriesLabelPosition) -> Self {
        self.legend = p;
        self
    }
    pub fn x_margin(mut self, m: f64) -> Self {
        self.x_margin = m;
        self
    }
}

/// At most about `max` points of `(x, y)`, keeping each bucket's minimum
/// and maximum in order so chattering stays visible. Non-finite points are dropped.
pub(crate) fn decimate(x: &[f64], y: &[f64], max: usize) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    let pts = (0..n)
        .map(|i| (x[i], y[i]))
        .filter(|(a, b)| a.is_finite() && b.is_finite());
    if n <= max {
        return pts.collect();
    }
    let all: Vec<(f64, f64)> = pts.collect();
    let bucket = (all.len() * 2).div_ceil(max).max(2);
    let mut out = Vec::with_capacity(max + 2);
    for c in all.chunks(bucket) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in c.iter().enumerate() {
            if p.1 < c[lo].1 {
                lo = i;
            }
            if p.1 > c[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(c[a]);
        if b != a {
            out.push(c[b]);
        }
    }
    out
}

/// Range of values with a margin; never empty.
fn span(vals: impl Iterator<Item = f64>, margin: f64) -> (f64, f64) {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let w = hi - lo;
    if w <= 1e-12 * lo.abs().max(1.0) {
        let d = (lo.abs() * 0.1).max(1e-3);
        return (lo - d, hi + d);
    }
    (lo - margin * w, hi + margin * w)
}

fn err<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> String + '_ {
    move |e| format!("drawing {what}: {e}")
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let e = err(&p.title);
    let (x0, x1) = span(
        p.series.iter().flat_map(|s| s.pts.iter().map(|q| q.0)),
        p.x_margin,
    );
    let (y0, y1) = span(
        p.series.iter().flat_map(|s| s.pts.iter().map(|q| q.1)),
        0.05,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc(p.x_desc.as_str())
        .y_desc(p.y_desc.as_str())
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(&e)?;
    for s in &p.series {
        let style = s.color.stroke_width(if s.dashed { 2 } else { 1 });
        let c = s.color;
        let dashed = s.dashed;
        if s.pts.len() < 100 {
            chart
                .draw_series(s.pts.iter().map(|q| Circle::new(*q, 3, c.filled())))
                .map_err(&e)?;
        }
        let anno = if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(s.pts.iter().copied(), 8, 5, style))
                .map_err(&e)?
        } else {
            chart
                .draw_series(LineSeries::new(s.pts.iter().copied(), style))
                .map_err(&e)?
        };
        anno.label(s.name.as_str()).legend(move |(x, y)| {
            if dashed {
                PathElement::new(vec![(x, y), (x + 7, y)], c.stroke_width(2))
            } else {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            }
        });
    }
    chart
        .configure_series_labels()
        .position(p.legend.clone())
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(120, 120, 120))
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(&e)?;
    Ok(())
}

fn draw_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
) -> Result<(), String> {
    let e = err(title);
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(&e)?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (a, p) in areas.iter().zip(panels) {
        draw_panel(a, p)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// Draw a figure to `dir/<stem>.png` and `dir/<stem>.svg` with `draw`.
fn write_both(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    draw: &dyn Fn(Backend<'_>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, String> {
    ensure_font()?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    draw(Backend::Png(
        BitMapBackend::new(&png, size).into_drawing_area(),
    ))?;
    draw(Backend::Svg(
        SVGBackend::new(&svg, size).into_drawing_area(),
    ))?;
    Ok(vec![png, svg])
}

/// The two backends a figure is drawn on.
pub(crate) enum Backend<'a> {
    Png(DrawingArea<BitMapBackend<'a>, Shift>),
    Svg(DrawingArea<SVGBackend<'a>, Shift>),
}

/// Write a figure of panels stacked vertically (PNG and SVG).
pub(crate) fn write_figure(
    dir: &Path,
    stem: &str,
    title: &str,
    panels: &[Panel],
) -> Result<Vec<PathBuf>, String> {
    let h = (320 * panels.len() as u32 + 40).max(480);
    write_both(dir, stem, (1100, h), &|b| match b {
        Backend::Png(a) => draw_panels(a, title, panels),
        Backend::Svg(a) => draw_panels(a, title, panels),
    })
}

/// Write a square x-y figure (PNG and SVG).
pub(crate) fn write_xy(
    dir: &Path,
    stem: &str,
    title: &str,
    panel: &Panel,
) -> Result<Vec<PathBuf>, String> {
    let panels = std::slice::from_ref(panel);
    write_both(dir, stem, (850, 800), &|b| match b {
        Backend::Png(a) => draw_panels(a, title, panels),
        Backend::Svg(a) => draw_panels(a, title, panels),
    })
}

// ---------------------------------------------------------------------------
// 3-D path

/// One path of a 3-D figure: world `(x, y, z)` points.
#[derive(Debug, Clone)]
pub(crate) struct Path3 {
    pub name: String,
    pub pts: Vec<(f64, f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
}

impl Path3 {
    pub fn from_cols(
        name: impl Into<String>,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        color: RGBColor,
        dashed: bool,
    ) -> Self {
        let n = x.len().min(y.len()).min(z.len());
        let step = n.div_ceil(3000).max(1);
        let mut pts: Vec<(f64, f64, f64)> = (0..n)
            .step_by(step)
            .map(|i| (x[i], y[i], z[i]))
            .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
            .collect();
        if n > 0 && !(n - 1).is_multiple_of(step) {
            pts.push((x[n - 1], y[n - 1], z[n - 1]));
        }
        Path3 {
            name: name.into(),
            pts,
            color,
            dashed,
        }
    }
}

fn draw_3d<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    paths: &[Path3],
) -> Result<(), String> {
    let e = err(title);
    root.fill(&WHITE).map_err(&e)?;
    let (x0, x1) = span(paths.iter().flat_map(|p| p.pts.iter().map(|q| q.0)), 0.05);
    let (y0, y1) = span(paths.iter().flat_map(|p| p.pts.iter().map(|q| q.1)), 0.05);
    let (z0, z1) = span(paths.iter().flat_map(|p| p.pts.iter().map(|q| q.2)), 0.05);
    // plotters' 3-D chart has its vertical axis second: draw (x, z, y) so altitude is up.
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(20)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(&e)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.3;
        p.yaw = 0.7;
        p.scale = 0.85;
        p.into_matrix()
    });
    let fx = |v: &f64| format!("x {v:.1} m");
    let fz = |v: &f64| format!("z {v:.1} m");
    let fy = |v: &f64| format!("y {v:.1} m");
    chart
        .configure_axes()
        .label_style(("sans-serif", 13))
        .light_grid_style(RGBColor(225, 225, 225))
        .max_light_lines(3)
        .x_formatter(&fx)
        .y_formatter(&fz)
        .z_formatter(&fy)
        .draw()
        .map_err(&e)?;
    for p in paths {
        let style = p.color.stroke_width(2);
        let pts = p.pts.iter().map(|q| (q.0, q.2, q.1));
        let c = p.color;
        let dashed = p.dashed;
        let anno = if p.dashed {
            // Dashes in 3-D: every other short run of points.
            let v: Vec<(f64, f64, f64)> = pts.collect();
            let mut last = None;
            for (i, chunk) in v.chunks(12).enumerate() {
                if i % 2 == 0 {
                    last = Some(
                        chart
                            .draw_series(LineSeries::new(chunk.iter().copied(), style))
                            .map_err(&e)?,
                    );
                }
            }
            match last {
                Some(a) => a,
                None => chart
                    .draw_series(LineSeries::new(v.iter().copied(), style))
                    .map_err(&e)?,
            }
        } else {
            chart.draw_series(LineSeries::new(pts, style)).map_err(&e)?
        };
        anno.label(p.name.as_str()).legend(move |(x, y)| {
            if dashed {
                PathElement::new(vec![(x, y), (x + 7, y)], c.stroke_width(2))
            } else {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            }
        });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(120, 120, 120))
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

/// Write a 3-D path figure (PNG and SVG).
pub(crate) fn write_3d(
    dir: &Path,
    stem: &str,
    title: &str,
    paths: &[Path3],
) -> Result<Vec<PathBuf>, String> {
    write_both(dir, stem, (1000, 850), &|b| match b {
        Backend::Png(a) => draw_3d(a, title, paths),
        Backend::Svg(a) => draw_3d(a, title, paths),
    })
}

// ---------------------------------------------------------------------------
// Flight plots

fn col<'a>(t: &'a Table, name: &str) -> Result<&'a [f64], String> {
    t.col(name)
        .ok_or_else(|| format!("trajectory.csv has no column `{name}`"))
}

fn deg(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| x.to_degrees()).collect()
}

fn diff(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

/// Read `dir/trajectory.csv`.
pub fn read_dir_trajectory(dir: &Path) -> Result<Table, String> {
    let p = dir.join("trajectory.csv");
    let t = record::read_trajectory(&p).map_err(|e| format!("reading {}: {e}", p.display()))?;
    if t.is_empty() {
        return Err(format!("{} has no rows", p.display()));
    }
    Ok(t)
}

/// Short run label from `dir/metrics.json` (`scenario A, nsmc + smo`), if present.
fn run_label(dir: &Path) -> String {
    let Ok(text) = std::fs::read_to_string(dir.join("metrics.json")) else {
        return String::new();
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return String::new();
    };
    let s = |k: &str| v[k].as_str().unwrap_or("?").to_string();
    format!(
        " — scenario {}, {} + {}, seed {}",
        s("scenario"),
        s("controller"),
        s("observer"),
        v["seed"]
    )
}

/// Draw the flight figures of `dir/trajectory.csv` into `dir`:
/// `fig5_attitude`, `fig6_path3d`, `fig7_xy`, `fig8_position`,
/// `controls`, `observer_error` (each `.png` and `.svg`). Returns the files.
pub fn write_flight_plots(dir: &Path) -> Result<Vec<PathBuf>, String> {
    ensure_font()?;
    let t = read_dir_trajectory(dir)?;
    let label = run_label(dir);
    let time = col(&t, "t")?;
    let mut files = Vec::new();
    let ts = "time t [s]";

    // Fig 5: roll and pitch against time.
    let mut panels = Vec::new();
    for (name, sym, d) in [("phi", "roll φ", "phi_d"), ("theta", "pitch θ", "theta_d")] {
        panels.push(Panel::new(
            sym.to_string(),
            ts,
            format!("{sym} [deg]"),
            vec![
                Series::line(
                    format!("{sym} (true)"),
                    time,
                    &deg(col(&t, name)?),
                    PALETTE[0],
                ),
                Series::line(
                    format!("{sym} estimate"),
                    time,
                    &deg(col(&t, &format!("{name}_hat"))?),
                    PALETTE[3],
                ),
                Series::reference(format!("{sym} desired"), time, &deg(col(&t, d)?)),
            ],
        ));
    }
    files.extend(write_figure(
        dir,
        "fig5_attitude",
        &format!("Attitude (Fig 5){label}"),
        &panels,
    )?);

    // Fig 6: 3-D path with the reference.
    let (x, y, z) = (col(&t, "x")?, col(&t, "y")?, col(&t, "z")?);
    let (xr, yr, zr) = (col(&t, "x_ref")?, col(&t, "y_ref")?, col(&t, "z_ref")?);
    let zmin = z
        .iter()
        .chain(zr)
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let floor = vec![zmin; z.len()];
    let paths = [
        Path3::from_cols(
            "flown, projected on the floor",
            x,
            y,
            &floor,
            RGBColor(190, 190, 190),
            false,
        ),
        Path3::from_cols("reference", xr, yr, zr, REF_COLOR, true),
        Path3::from_cols("flown", x, y, z, PALETTE[0], false),
    ];
    files.extend(write_3d(
        dir,
        "fig6_path3d",
        &format!("3-D path (Fig 6){label}"),
        &paths,
    )?);

    // Fig 7: x-y path with the reference.
    let p = Panel::new(
        "x-y path",
        "x [m]",
        "y [m]",
        vec![
            Series::reference("reference", xr, yr),
            Series::line("flown", x, y, PALETTE[0]),
        ],
    )
    .legend(SeriesLabelPosition::LowerRight)
    .x_margin(0.05);
    files.extend(write_xy(
        dir,
        "fig7_xy",
        &format!("x-y path (Fig 7){label}"),
        &p,
    )?);

    // Fig 8: x, y, z against time with the reference.
    let mut panels = Vec::new();
    for (c, v, r) in [("x", x, xr), ("y", y, yr), ("z", z, zr)] {
        panels.push(
            Panel::new(
                c.to_string(),
                ts,
                format!("{c} [m]"),
                vec![
                    Series::line(format!("{c} (true)"), time, v, PALETTE[0]),
                    Series::reference(format!("{c} reference"), time, r),
                ],
            )
            .legend(SeriesLabelPosition::LowerRight),
        );
    }
    files.extend(write_figure(
        dir,
        "fig8_position",
        &format!("Position (Fig 8){label}"),
        &panels,
    )?);

    // Control inputs.
    let mut panels = Vec::new();
    for (i, (u, what)) in [
        ("u1", "roll thrust"),
        ("u2", "pitch thrust"),
        ("u3", "yaw input"),
        ("u4", "total thrust"),
    ]
    .iter()
    .enumerate()
    {
        panels.push(Panel::new(
            format!("{u}: {what}"),
            ts,
            format!("{u} [N]"),
            vec![Series::line(*u, time, col(&t, u)?, PALETTE[i])],
        ));
    }
    files.extend(write_figure(
        dir,
        "controls",
        &format!("Control inputs{label}"),
        &panels,
    )?);

    // Observer estimation error.
    let mut ang = Vec::new();
    let mut rate = Vec::new();
    for (i, (a, r, sym)) in [
        ("phi", "phidot", "φ"),
        ("theta", "thetadot", "θ"),
        ("psi", "psidot", "ψ"),
    ]
    .iter()
    .enumerate()
    {
        ang.push(Series::line(
            format!("{sym} estimate − true"),
            time,
            &deg(&diff(col(&t, &format!("{a}_hat"))?, col(&t, a)?)),
            PALETTE[i],
        ));
        rate.push(Series::line(
            format!("d{sym}/dt estimate − true"),
            time,
            &deg(&diff(col(&t, &format!("{r}_hat"))?, col(&t, r)?)),
            PALETTE[i],
        ));
    }
    let panels = [
        Panel::new("angle estimation error", ts, "estimate − true [deg]", ang),
        Panel::new("rate estimation error", ts, "estimate − true [deg/s]", rate),
    ];
    files.extend(write_figure(
        dir,
        "observer_error",
        &format!("Observer estimation error{label}"),
        &panels,
    )?);
    Ok(files)
}

// ---------------------------------------------------------------------------
// Latency plots

/// One interval of the latency log.
#[derive(Debug, Clone)]
pub struct LoggedInterval {
    pub tag: String,
    /// Start relative to the log's base time [s].
    pub start_s: f64,
    pub hist: Histogram<u64>,
}

fn base64_decode(s: &str) -> Result<Vec<u8>, String> {
    fn val(c: u8) -> Option<u32> {
        match c {
            b'A'..=b'Z' => Some((c - b'A') as u32),
            b'a'..=b'z' => Some((c - b'a') as u32 + 26),
            b'0'..=b'9' => Some((c - b'0') as u32 + 52),
            b'+' => Some(62),
            b'/' => Some(63),
            _ => None,
        }
    }
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        if c == b'=' || c.is_ascii_whitespace() {
            continue;
        }
        let v = val(c).ok_or_else(|| format!("bad base64 character {:?}", c as char))?;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Ok(out)
}

/// Read every interval of an HdrHistogram V2 interval log.
pub fn read_hlog(path: &Path) -> Result<Vec<LoggedInterval>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let mut de = Deserializer::new();
    let mut out = Vec::new();
    for entry in IntervalLogIterator::new(&bytes) {
        match entry {
            Ok(LogEntry::Interval(i)) => {
                let raw = base64_decode(i.encoded_histogram())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                let hist: Histogram<u64> = de
                    .deserialize(&mut &raw[..])
                    .map_err(|e| format!("{}: bad histogram: {e:?}", path.display()))?;
                out.push(LoggedInterval {
                    tag: i
                        .tag()
                        .map(|t| t.as_str().to_string())
                        .unwrap_or_else(|| "untagged".into()),
                    start_s: i.start_timestamp().as_secs_f64(),
                    hist,
                });
            }
            Ok(_) => {}
            Err(e) => return Err(format!("{}: bad interval log: {e:?}", path.display())),
        }
    }
    Ok(out)
}

/// The total histogram of every tag, in chain order (known tags first).
pub fn totals(intervals: &[LoggedInterval]) -> Vec<(String, Histogram<u64>)> {
    let mut m: BTreeMap<String, Histogram<u64>> = BTreeMap::new();
    for i in intervals {
        match m.get_mut(&i.tag) {
            Some(h) => {
                let _ = h.add(&i.hist);
            }
            None => {
                let mut h = i.hist.clone();
                h.auto(true);
                m.insert(i.tag.clone(), h);
            }
        }
    }
    let order = |t: &str| {
        crate::latency::Metric::ALL
            .iter()
            .position(|m| m.name() == t)
            .unwrap_or(usize::MAX)
    };
    let mut v: Vec<(String, Histogram<u64>)> = m.into_iter().collect();
    v.sort_by_key(|(t, _)| (order(t), t.clone()));
    v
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

fn draw_percentiles<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    hists: &[(String, Histogram<u64>)],
) -> Result<(), String> {
    let e = err(title);
    root.fill(&WHITE).map_err(&e)?;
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
pub fn write_latency_plots(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let path = dir.join("latency.hlog");
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let intervals = read_hlog(&path)?;
    let hists = totals(&intervals);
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
    let tag = crate::latency::Metric::StartJitter.name();
    let jit: Vec<&LoggedInterval> = intervals
        .iter()
        .filter(|i| i.tag == tag && !i.hist.is_empty())
        .collect();
    if !jit.is_empty() {
        let t0 = intervals
            .iter()
            .map(|i| i.start_s)
            .fold(f64::INFINITY, f64::min);
        let t: Vec<f64> = jit.iter().map(|i| i.start_s - t0).collect();
        let q = |f: &dyn Fn(&Histogram<u64>) -> u64| {
            jit.iter()
                .map(|i| f(&i.hist) as f64 / 1000.0)
                .collect::<Vec<f64>>()
        };
        let panel = Panel::new(
            "tick start jitter per 1 s interval",
            "run time [s] (interval start)",
            "start jitter [µs]",
            vec![
                Series {
                    name: "p50".into(),
                    pts: t
                        .iter()
                        .copied()
                        .zip(q(&|h| h.value_at_quantile(0.5)))
                        .collect(),
                    color: PALETTE[0],
                    dashed: false,
                },
                Series {
                    name: "p99".into(),
                    pts: t
                        .iter()
                        .copied()
                        .zip(q(&|h| h.value_at_quantile(0.99)))
                        .collect(),
                    color: PALETTE[3],
                    dashed: false,
                },
                Series {
                    name: "max".into(),
                    pts: t.iter().copied().zip(q(&|h| h.max())).collect(),
                    color: PALETTE[1],
                    dashed: false,
                },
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

/// Width and height of a PNG file, decoding it fully (to check a written plot).
pub fn png_size(path: &Path) -> Result<(u32, u32), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    if bytes.len() < 8 || &bytes[..8] != b"\x89PNG\r\n\x1a\n" {
        return Err(format!("{} is not a PNG file", path.display()));
    }
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| format!("decoding {}: {e}", path.display()))?;
    Ok((img.width(), img.height()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trip_of_known_text() {
        assert_eq!(
            base64_decode("aGVsbG8gd29ybGQ=").expect("decode"),
            b"hello world"
        );
        assert_eq!(base64_decode("YQ==").expect("decode"), b"a");
    }

    #[test]
    fn percentile_labels() {
        assert_eq!(pct_label(2f64.log10()), "50%");
        assert_eq!(pct_label(1.0), "90%");
        assert_eq!(pct_label(2.0), "99%");
        assert_eq!(pct_label(3.0), "99.9%");
        assert_eq!(pct_label(4.0), "99.99%");
    }

    #[test]
    fn decimate_keeps_extremes() {
        let x: Vec<f64> = (0..10_000).map(|i| i as f64).collect();
        let y: Vec<f64> = (0..10_000)
            .map(|i| if i == 5003 { 100.0 } else { (i % 2) as f64 })
            .collect();
        let d = decimate(&x, &y, 1000);
        assert!(d.len() <= 1100);
        assert!(d.iter().any(|p| p.1 == 100.0));
    }
}
