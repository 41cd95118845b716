//! Drawing primitives: panels of line series stacked into a figure, a
//! square x-y figure and a 3-D path figure, each written as PNG and SVG.

use std::path::{Path, PathBuf};

use super::PlotError;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::font::ensure_font;

/// Line colours; the reference is black.
pub const PALETTE: [RGBColor; 10] = [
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
/// The reference's colour.
pub const REF_COLOR: RGBColor = RGBColor(0, 0, 0);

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
pub(crate) fn span(vals: impl Iterator<Item = f64>, margin: f64) -> (f64, f64) {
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

/// A drawing failure, before [`write_both`] names its file: the figure's
/// title and the backend's error.
pub(crate) struct DrawFail {
    figure: String,
    source: Box<dyn std::error::Error + Send + Sync>,
}

/// Wrap a backend error of drawing the figure titled `what`.
pub(crate) fn err<E: std::error::Error + Send + Sync + 'static>(
    what: &str,
) -> impl Fn(E) -> DrawFail + '_ {
    move |e| DrawFail {
        figure: what.to_string(),
        source: Box::new(e),
    }
}

impl DrawFail {
    fn into_plot_error(self, path: &Path) -> PlotError {
        PlotError::Draw {
            path: path.to_path_buf(),
            figure: self.figure,
            source: self.source,
        }
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), DrawFail>
where
    DB::ErrorType: 'static,
{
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
) -> Result<(), DrawFail>
where
    DB::ErrorType: 'static,
{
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
pub(crate) fn write_both(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    draw: &dyn Fn(Backend<'_>) -> Result<(), DrawFail>,
) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font()?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    draw(Backend::Png(
        BitMapBackend::new(&png, size).into_drawing_area(),
    ))
    .map_err(|f| f.into_plot_error(&png))?;
    draw(Backend::Svg(
        SVGBackend::new(&svg, size).into_drawing_area(),
    ))
    .map_err(|f| f.into_plot_error(&svg))?;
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
) -> Result<Vec<PathBuf>, PlotError> {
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
) -> Result<Vec<PathBuf>, PlotError> {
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

/// The view of the 3-D path figures: pitched and turned so that the
/// climb and both horizontal axes show.
fn view_3d(
    mut p: plotters::coord::ranged3d::ProjectionMatrixBuilder,
) -> plotters::coord::ranged3d::ProjectionMatrix {
    p.pitch = 0.3;
    p.yaw = 0.7;
    p.scale = 0.85;
    p.into_matrix()
}

fn draw_3d<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    paths: &[Path3],
) -> Result<(), DrawFail>
where
    DB::ErrorType: 'static,
{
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
    chart.with_projection(view_3d);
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
) -> Result<Vec<PathBuf>, PlotError> {
    write_both(dir, stem, (1000, 850), &|b| match b {
        Backend::Png(a) => draw_3d(a, title, paths),
        Backend::Svg(a) => draw_3d(a, title, paths),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
