//! Plots: the paper's flight figures (Figs 5-8, the control inputs, the
//! observer error) from typed rows, and the latency figures (percentile
//! distribution of every histogram, start jitter over time) from
//! `latency.hlog`. Every figure is written as PNG and SVG.
//!
//! * [`font`]: the TrueType font, loaded at run time;
//! * [`draw`]: panels, series, x-y and 3-D figures;
//! * [`figures`]: one function per flight figure, shared by `sim`,
//!   `launch`, `plot DIR` and `compare`;
//! * [`latency`]: the HLOG reader and the latency figures;
//! * [`sweep`]: the figures of a sweep (distributions, success against each drawn parameter).

#![warn(missing_docs)]

pub mod draw;
pub mod figures;
pub mod font;
pub mod latency;
pub mod sweep;

use std::path::{Path, PathBuf};

pub use draw::{PALETTE, REF_COLOR};
pub use figures::{write_flight_plots, Run};
pub use font::{ensure_font, FONT_PATHS};
pub use latency::{for_each_interval, summarize, write_latency_plots, HlogSummary, LoggedInterval};

use quad_flight::config::FlightConfig;
use quad_flight::Row;
use quad_record::{self as record, Decimated};

/// A figure that could not be drawn, or its data read. Every message is
/// one line naming the file (or the font paths tried) and what failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No font could be loaded from `$QUAD_PLOT_FONT` or [`FONT_PATHS`].
    #[error(
        "no usable TrueType font for the plots: install fonts-dejavu-core (apt-get install fonts-dejavu-core) or set QUAD_PLOT_FONT=/path/to/font.ttf; looked at {}",
        tried.join(", ")
    )]
    Font {
        /// The paths tried.
        tried: Vec<String>,
    },
    /// The drawing backend failed on `figure` (its title) while writing `path`.
    #[error("drawing {figure} into {}: {source}", path.display())]
    Draw {
        /// The file being written.
        path: PathBuf,
        /// The figure's title.
        figure: String,
        /// What the backend said.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Reading `trajectory.csv` or `latency.hlog`, or creating the folder of the figures.
    #[error("{what} {}: {source}", path.display())]
    Io {
        /// `reading` or `creating`.
        what: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// The interval log (`latency.hlog`) cannot be read.
    #[error(transparent)]
    Hlog(#[from] quad_latency::hlog::HlogError),
    /// `trajectory.csv` with a header and no row.
    #[error("{} has no rows", .0.display())]
    NoRows(PathBuf),
    /// Flight figures asked for without any row.
    #[error("no rows to plot")]
    Empty,
}

impl PlotError {
    /// Wrap an I/O error of reading `path`.
    pub(crate) fn reading(path: &Path) -> impl Fn(std::io::Error) -> PlotError + '_ {
        move |source| PlotError::Io {
            what: "reading",
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The decimated rows of `dir/trajectory.csv`, read as a stream of typed
/// rows (constant memory for any flight length).
pub fn read_dir_rows(dir: &Path) -> Result<Vec<Row>, PlotError> {
    let p = dir.join("trajectory.csv");
    let what = PlotError::reading(&p);
    let mut d = Decimated::new();
    let mut n = 0u64;
    for r in record::read_rows(&p).map_err(&what)? {
        d.push(&r.map_err(&what)?);
        n += 1;
    }
    if n == 0 {
        return Err(PlotError::NoRows(p.clone()));
    }
    Ok(d.into_rows())
}

/// The end of every figure title: ` — scenario A, nsmc + smo, seed 1`.
pub fn run_label(cfg: &FlightConfig) -> String {
    let name = |v: serde_json::Result<serde_json::Value>| {
        v.ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_else(|| "?".into())
    };
    format!(
        " — scenario {}, {} + {}, seed {}",
        cfg.scenario.name(),
        cfg.controller_label(),
        name(serde_json::to_value(cfg.observer_kind())),
        cfg.seed
    )
}

/// [`run_label`] from `dir/metrics.json`, or nothing without it.
pub fn dir_label(dir: &Path) -> String {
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
