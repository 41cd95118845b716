//! The TrueType font of the plots, loaded at run time (plotters'
//! `ab_glyph` backend, no system font libraries): the file named by
//! `QUAD_PLOT_FONT`, or the first of [`FONT_PATHS`] that exists. On
//! Debian/Ubuntu the package `fonts-dejavu-core` provides the first path.

use std::sync::OnceLock;

use super::PlotError;

use plotters::style::FontStyle;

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
pub fn ensure_font() -> Result<(), PlotError> {
    // The paths tried, when none worked.
    static FONT: OnceLock<Result<(), Vec<String>>> = OnceLock::new();
    FONT.get_or_init(|| {
        let env = std::env::var("QUAD_PLOT_FONT")
            .ok()
            .filter(|s| !s.is_empty());
        let candidates: Vec<String> = env
            .iter()
            .cloned()
            .chain(FONT_PATHS.iter().map(|s| s.to_string()))
            .collect();
        for p in &candidates {
            let Ok(bytes) = std::fs::read(p) else {
                continue;
            };
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            let mut ok = true;
            for family in ["sans-serif", "serif", "monospace"] {
                ok &= plotters::style::register_font(family, FontStyle::Normal, bytes).is_ok();
            }
            if ok {
                return Ok(());
            }
        }
        Err(candidates)
    })
    .clone()
    .map_err(|tried| PlotError::Font { tried })
}
