//! The flight record: `trajectory.csv` (one row per tick) and its reader.
//! `sim` and `launch` both write through [`write_trajectory`], so equal rows
//! give byte-identical files. Floats are written in Rust's shortest
//! round-trip form, so the file holds the exact bits.

use std::io::{self, Write};
use std::path::Path;

use crate::flight::Row;

/// Column names of `trajectory.csv`, in order. True state in SI units and
/// radians; `_hat` are estimates; `s_*` the sliding variables.
pub fn header() -> Vec<String> {
    let mut h = vec!["tick".to_string(), "t".to_string()];
    h.extend(quad_common::STATE_NAMES.iter().map(|s| s.to_string()));
    for s in [
        "phi_hat",
        "theta_hat",
        "psi_hat",
        "phidot_hat",
        "thetadot_hat",
        "psidot_hat",
    ] {
        h.push(s.into());
    }
    for s in ["phi_meas", "theta_meas", "psi_meas"] {
        h.push(s.into());
    }
    for s in ["u1", "u2", "u3", "u4", "Omega"] {
        h.push(s.into());
    }
    for s in ["x_ref", "y_ref", "z_ref", "phi_d", "theta_d", "psi_d"] {
        h.push(s.into());
    }
    for c in quad_common::CHANNELS {
        h.push(format!("s_{c}"));
    }
    h
}

/// Append one row's fields to `out` (no allocation beyond `out`'s growth).
pub fn format_row(r: &Row, out: &mut String) {
    use std::fmt::Write as _;
    fn push(out: &mut String, v: f64) {
        let _ = write!(out, ",{v}");
    }
    let _ = write!(out, "{}", r.tick);
    let out = &mut *out;
    push(out, r.t_s);
    for v in r.truth.iter() {
        push(out, *v);
    }
    for v in r.est.angles.iter().chain(r.est.rates.iter()) {
        push(out, *v);
    }
    for v in r.meas.angles {
        push(out, v);
    }
    for v in r.cmd.u {
        push(out, v);
    }
    push(out, r.omega);
    for v in r.reference.pos {
        push(out, v);
    }
    for v in r.cmd.angle_ref {
        push(out, v);
    }
    for v in r.cmd.sliding {
        push(out, v);
    }
    out.push('\n');
}

/// Write `trajectory.csv`.
pub fn write_trajectory(path: &Path, rows: &[Row]) -> io::Result<()> {
    let f = std::fs::File::create(path)?;
    let mut w = io::BufWriter::with_capacity(1 << 20, f);
    writeln!(w, "{}", header().join(","))?;
    let mut line = String::with_capacity(1024);
    for r in rows {
        line.clear();
        format_row(r, &mut line);
        w.write_all(line.as_bytes())?;
    }
    w.flush()
}

/// A parsed `trajectory.csv`: the header and the columns as vectors.
#[derive(Debug, Clone)]
pub struct Table {
    pub header: Vec<String>,
    pub cols: Vec<Vec<f64>>,
}

impl Table {
    pub fn col(&self, name: &str) -> Option<&[f64]> {
        self.header
            .iter()
            .position(|h| h == name)
            .map(|i| self.cols[i].as_slice())
    }
    pub fn len(&self) -> usize {
        self.cols.first().map_or(0, |c| c.len())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Read a `trajectory.csv` written by [`write_trajectory`].
pub fn read_trajectory(path: &Path) -> io::Result<Table> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| io::Error::other("empty file"))?
        .split(',')
        .map(String::from)
        .collect();
    let mut cols = vec![Vec::new(); header.len()];
    for (n, l) in lines.enumerate() {
        let fields: Vec<&str> = l.split(',').collect();
        if fields.len() != header.len() {
            return Err(io::Error::other(format!(
                "row {} has {} fields, expected {}",
                n + 1,
                fields.len(),
                header.len()
            )));
        }
        for (i, f) in fields.iter().enumerate() {
            let v: f64 = f
                .parse()
                .map_err(|_| io::Error::other(format!("row {}: bad number `{f}`", n + 1)))?;
            cols[i].push(v);
        }
    }
    Ok(Table { header, cols })
}
