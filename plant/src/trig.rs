//! sin and cos of the plant's angles (docs/decisions.md I1): the `libm`
//! crate's `sincos`, with its `|x| <= pi/4` path written out here so that it
//! inlines into the right-hand side (`libm::sincos` is not `#[inline]`).
//! The same bits as `libm::sincos` for every `x` (test below); beyond `pi/4`
//! it is `libm::sincos` itself.
//!
//! The kernels are FreeBSD's msun `k_sin.c` and `k_cos.c` (as ported in the
//! `libm` crate), under this notice:
//!
//! > Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
//! > Developed at SunPro, a Sun Microsystems, Inc. business.
//! > Permission to use, copy, modify, and distribute this software is freely
//! > granted, provided that this notice is preserved.

// The literals of k_sin.c and k_cos.c as written there (and in the `libm` crate).
#![allow(clippy::excessive_precision)]

use wide::f64x4;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `k_sin(x, 0, 0)`: sin on `[-pi/4, pi/4]`.
#[inline(always)]
fn k_sin(x: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x + v * (S1 + z * r)
}

/// `k_cos(x, 0)`: cos on `[-pi/4, pi/4]`.
#[inline(always)]
fn k_cos(x: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * 0.0))
}

/// `(sin x, cos x)` with the bits of `libm::sincos(x)`.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let ix = ((x.to_bits() >> 32) as u32) & 0x7fff_ffff;
    if ix <= 0x3fe9_21fb {
        // |x| ~< pi/4; below 2^-27 sqrt(2): (x, 1), as libm.
        if ix < 0x3e46_a09e {
            return (x, 1.0);
        }
        return (k_sin(x), k_cos(x));
    }
    libm::sincos(x)
}

/// The high word of `|x|`, as `sin_cos` tests it.
#[inline(always)]
fn high_abs(x: f64) -> u32 {
    ((x.to_bits() >> 32) as u32) & 0x7fff_ffff
}

/// `[sin_cos(a[0]), sin_cos(a[1]), sin_cos(a[2])]`, the same bits: when all
/// three take the kernels' path (`2^-27 sqrt(2) <= |a| <= pi/4`, every tick
/// of a flight but the first few), `k_sin` and `k_cos` run on the three
/// angles at once in `wide`'s four-lane vectors (the third angle twice; SSE2:
/// two lanes an instruction), each lane with `k_sin`'s and `k_cos`'s
/// operations in their order: IEEE products and sums, lane by lane, so the
/// same bits (the plant's right-hand side was a quarter of a
/// sweep's time, its scalar sin and cos the larger part of it).
#[inline(always)]
pub fn sin_cos3(a: [f64; 3]) -> [(f64, f64); 3] {
    let kernel = |x: f64| (0x3e46_a09e..=0x3fe9_21fb).contains(&high_abs(x));
    if !(kernel(a[0]) && kernel(a[1]) && kernel(a[2])) {
        return a.map(sin_cos);
    }
    let x = f64x4::from([a[0], a[1], a[2], a[2]]);
    let z = x * x;
    let w = z * z;
    // k_sin
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    let sn = (x + v * (S1 + z * r)).to_array();
    // k_cos
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cs = (w + (((1.0 - w) - hz) + (z * r - x * 0.0))).to_array();
    [(sn[0], cs[0]), (sn[1], cs[1]), (sn[2], cs[2])]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(x: f64) {
        let (s, c) = sin_cos(x);
        for a in [[x, 0.5, -0.3], [0.1, x, 0.7], [-0.2, 0.4, x], [x, x, x]] {
            let got = sin_cos3(a).map(|(s, c)| (s.to_bits(), c.to_bits()));
            let want = a.map(libm::sincos).map(|(s, c)| (s.to_bits(), c.to_bits()));
            assert_eq!(got, want, "sin_cos3 {a:?}");
        }
        let (ls, lc) = libm::sincos(x);
        assert_eq!(
            (s.to_bits(), c.to_bits()),
            (ls.to_bits(), lc.to_bits()),
            "x = {x:e}"
        );
    }

    #[test]
    fn the_bits_of_libm_sincos() {
        for x in [
            0.0,
            -0.0,
            1e-300,
            -5e-324,
            1e-9,
            1.0e-8,
            -2.0e-8,
            std::f64::consts::FRAC_PI_4,
            -std::f64::consts::FRAC_PI_4,
            f64::from_bits(0x3fe9_21fb_0000_0000),
            f64::from_bits(0x3fe9_21fc_0000_0000),
            1.0,
            -3.0,
            100.0,
            1e6,
            f64::INFINITY,
            f64::NAN,
        ] {
            same(x);
        }
        // Every scale from 2^-40 to 2^3, densely around the branch points.
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        for _ in 0..200_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let m = (state >> 11) as f64 / (1u64 << 53) as f64; // [0, 1)
            let e = ((state & 0xff) % 44) as i32 - 40;
            let x = (1.0 + m) * 2f64.powi(e);
            same(x);
            same(-x);
        }
        for i in -2000..2000 {
            same(f64::from_bits(
                std::f64::consts::FRAC_PI_4.to_bits().wrapping_add_signed(i),
            ));
            same(f64::from_bits(
                0x3e46_a09e_0000_0000_u64.wrapping_add_signed(i),
            ));
        }
    }
}
