//! `trajectory.csv`: one row per tick, and its typed streaming reader.
//! `sim` and `launch` both write through [`format_row`] (from
//! [`super::FlightRecord`]), so equal rows give byte-identical files. Floats
//! are written in their shortest round-trip form (`zmij`), so the file holds
//! the exact bits and [`RowReader`] gets them back.

use std::io::{self, BufRead};
use std::path::Path;

use quad_flight::Row;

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
/// Floats in their shortest round-trip form (`zmij`, the formatter
/// `serde_json` uses, much faster than `std::fmt`'s); NaN and the
/// infinities as `std::fmt` writes them.
pub fn format_row(r: &Row, out: &mut String) {
    out.push_str(itoa::Buffer::new().format(r.tick));
    let mut f = zmij::Buffer::new();
    let mut push = |v: f64| {
        out.push(',');
        out.push_str(f.format(v));
    };
    push(r.t_s);
    r.truth.iter().for_each(|v| push(*v));
    r.est
        .angles
        .iter()
        .chain(&r.est.rates)
        .for_each(|v| push(*v));
    r.meas.angles.iter().chain(&r.cmd.u).for_each(|v| push(*v));
    push(r.omega);
    r.reference
        .pos
        .iter()
        .chain(&r.cmd.angle_ref)
        .for_each(|v| push(*v));
    r.cmd.sliding.iter().for_each(|v| push(*v));
    out.push('\n');
}

/// Number of columns of `trajectory.csv` (the length of [`header`]).
pub const COLUMNS: usize = 2 + 12 + 6 + 3 + 5 + 6 + 6;

/// Reads `trajectory.csv` one typed [`Row`] at a time (constant memory).
///
/// The file holds a subset of a [`Row`]: truth, estimated angles and rates,
/// measured angles, `u`, `Omega`, the reference position, the desired angles
/// and the sliding variables. Everything else (gyro, measured position and
/// velocity, the estimator's corrections, the reference's velocity and
/// acceleration) reads as zero. The columns are checked against [`header`]
/// once, so a renamed or reordered column is an error, not a wrong figure.
pub struct RowReader<R> {
    input: R,
    line: String,
    line_no: usize,
}

/// Open `path` for [`RowReader`].
pub fn read_rows(path: &Path) -> io::Result<RowReader<io::BufReader<std::fs::File>>> {
    let f = std::fs::File::open(path)?;
    RowReader::new(io::BufReader::with_capacity(1 << 16, f))
}

impl<R: BufRead> RowReader<R> {
    /// Check the header line and get ready to read rows.
    pub fn new(mut input: R) -> io::Result<Self> {
        let mut line = String::new();
        if input.read_line(&mut line)? == 0 {
            return Err(io::Error::other("empty file (no header line)"));
        }
        let expected = header().join(",");
        if line.trim_end() != expected {
            return Err(io::Error::other(format!(
                "unexpected header: `{}`, expected `{expected}`",
                line.trim_end()
            )));
        }
        Ok(RowReader {
            input,
            line,
            line_no: 1,
        })
    }

    fn parse(&self) -> io::Result<Row> {
        let n = self.line_no;
        let mut v = [0.0f64; COLUMNS];
        let mut fields = self.line.trim_end().split(',');
        let tick_field = fields.next().unwrap_or("");
        let tick: u64 = tick_field
            .parse()
            .map_err(|_| io::Error::other(format!("line {n}: bad tick `{tick_field}`")))?;
        let mut count = 1;
        for f in fields {
            if count >= COLUMNS {
                count += 1;
                continue;
            }
            v[count] = f
                .parse()
                .map_err(|_| io::Error::other(format!("line {n}: bad number `{f}`")))?;
            count += 1;
        }
        if count != COLUMNS {
            return Err(io::Error::other(format!(
                "line {n} has {count} fields, expected {COLUMNS}"
            )));
        }
        Ok(row_of(tick, &v))
    }
}

/// The [`Row`] of one parsed line (`v[0]`, the tick column, is ignored).
fn row_of(tick: u64, v: &[f64; COLUMNS]) -> Row {
    let take = |from: usize, out: &mut [f64]| out.copy_from_slice(&v[from..from + out.len()]);
    let mut r = Row::zeroed();
    r.tick = tick;
    r.t_s = v[1];
    take(2, r.truth.as_mut_slice());
    take(14, &mut r.est.angles);
    take(17, &mut r.est.rates);
    take(20, &mut r.meas.angles);
    take(23, &mut r.cmd.u);
    r.omega = v[27];
    take(28, &mut r.reference.pos);
    take(31, &mut r.cmd.angle_ref);
    take(34, &mut r.cmd.sliding);
    r
}

impl<R: BufRead> Iterator for RowReader<R> {
    type Item = io::Result<Row>;
    fn next(&mut self) -> Option<io::Result<Row>> {
        self.line.clear();
        match self.input.read_line(&mut self.line) {
            Ok(0) => None,
            Ok(_) => {
                self.line_no += 1;
                Some(self.parse())
            }
            Err(e) => Some(Err(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_has_columns_entries() {
        assert_eq!(header().len(), COLUMNS);
    }

    #[test]
    fn a_row_reads_back_with_the_same_bits() {
        let mut r = Row::zeroed();
        r.tick = 7;
        r.t_s = 0.007;
        for (i, v) in r.truth.iter_mut().enumerate() {
            *v = (i as f64 + 0.1).sqrt() * 1e-3;
        }
        r.est.angles = [0.1, -0.2, 1.0 / 3.0];
        r.est.rates = [f64::MIN_POSITIVE, -0.0, 2.5];
        r.meas.angles = [1e-300, 3.0, -7.25];
        r.cmd.u = [0.1, 0.2, 0.3, 9.81 * 0.65];
        r.omega = 12.5;
        r.reference.pos = [3.0, 3.0, 0.0];
        r.cmd.angle_ref = [0.01, -0.02, 0.0];
        r.cmd.sliding = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut text = header().join(",");
        text.push('\n');
        format_row(&r, &mut text);
        let back: Vec<Row> = RowReader::new(text.as_bytes())
            .expect("header")
            .collect::<io::Result<_>>()
            .expect("rows");
        assert_eq!(back.len(), 1);
        let b = back[0];
        assert_eq!((b.tick, b.t_s.to_bits()), (7, r.t_s.to_bits()));
        assert_eq!(b.truth, r.truth);
        assert_eq!((b.est.angles, b.est.rates), (r.est.angles, r.est.rates));
        assert_eq!(b.est.rates[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(b.meas.angles, r.meas.angles);
        assert_eq!((b.cmd.u, b.omega), (r.cmd.u, r.omega));
        assert_eq!(b.reference.pos, r.reference.pos);
        assert_eq!(
            (b.cmd.angle_ref, b.cmd.sliding),
            (r.cmd.angle_ref, r.cmd.sliding)
        );
    }

    #[test]
    fn every_float_reads_back_with_its_bits() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut specials = vec![0.0, -0.0, 1.0, -1.0, 0.1, 1e-7, 1e16, 123456789.0];
        specials.extend([f64::MIN_POSITIVE, f64::MAX, f64::MIN, f64::EPSILON, 5e-324]);
        specials.extend([f64::INFINITY, f64::NEG_INFINITY]);
        let mut r = Row::zeroed();
        for i in 0..200_000 {
            // xorshift64 over raw bit patterns: every exponent, subnormals too.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = specials.get(i).copied().unwrap_or(f64::from_bits(x));
            r.truth[i % 12] = v;
            let mut line = String::new();
            format_row(&r, &mut line);
            let field = line.trim_end().split(',').nth(2 + i % 12).expect("field");
            let back: f64 = field.parse().expect("parses");
            assert!(
                back.to_bits() == v.to_bits() || (v.is_nan() && back.is_nan()),
                "{v:e} written as {field}"
            );
        }
    }

    #[test]
    fn a_renamed_column_or_a_short_line_is_an_error() {
        let bad = header().join(",").replace("z_ref", "zref") + "\n";
        assert!(RowReader::new(bad.as_bytes()).is_err());
        let short = header().join(",") + "\n1,0.001,2\n";
        let mut rd = RowReader::new(short.as_bytes()).expect("header");
        let e = rd.next().expect("a line").expect_err("too few fields");
        assert!(e.to_string().contains("line 2"), "{e}");
    }
}
