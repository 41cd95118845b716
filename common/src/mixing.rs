//! Rotor mixing of eq (2) and its inverse (docs/decisions.md R1).
//!
//! `u1 = t(O4^2 - O2^2)`, `u2 = t(O3^2 - O1^2)`, `u3 = d(O2^2 + O4^2 - O1^2 - O3^2)`,
//! `u4 = t(O1^2 + O2^2 + O3^2 + O4^2)`, `Omega = O2 + O4 - O1 - O3`.

use crate::params::QuadParams;

/// Eq (2) (docs/decisions.md R1, P5): inputs `[u1, u2, u3, u4]` from squared
/// rotor speeds `Oi^2` \[rad^2/s^2\].
pub fn mix(omega_sq: [f64; 4], p: &QuadParams) -> [f64; 4] {
    let t = p.thrust_factor_ns2;
    let d = p.drag_factor();
    let [o1, o2, o3, o4] = omega_sq;
    [
        t * (o4 - o2),
        t * (o3 - o1),
        d * (o2 + o4 - o1 - o3),
        t * (o1 + o2 + o3 + o4),
    ]
}

/// Inverse of eq (2) (docs/decisions.md R1): squared rotor speeds `Oi^2` \[rad^2/s^2\] from `u`, each
/// clipped at zero (a rotor cannot produce negative thrust).
#[inline]
pub fn omega_squared(u: [f64; 4], p: &QuadParams) -> [f64; 4] {
    let t = p.thrust_factor_ns2;
    let d = p.drag_factor();
    // Solve the 4x4 linear system by hand (it is sparse):
    //   O4 - O2 = u1/t, O3 - O1 = u2/t, (O2 + O4) - (O1 + O3) = u3/d, sum = u4/t.
    let a = u[0] / t; // O4 - O2
    let b = u[1] / t; // O3 - O1
    let c = u[2] / d; // (O2 + O4) - (O1 + O3)
    let s = u[3] / t; // (O2 + O4) + (O1 + O3)
    let even = 0.5 * (s + c); // O2 + O4
    let odd = 0.5 * (s - c); // O1 + O3
    let o2 = 0.5 * (even - a);
    let o4 = 0.5 * (even + a);
    let o1 = 0.5 * (odd - b);
    let o3 = 0.5 * (odd + b);
    [o1.max(0.0), o2.max(0.0), o3.max(0.0), o4.max(0.0)]
}

/// Residual rotor speed `Omega = O2 + O4 - O1 - O3` \[rad/s\] of eq (2) for
/// inputs `u` (docs/decisions.md R1).
#[inline]
pub fn residual_omega(u: [f64; 4], p: &QuadParams) -> f64 {
    let sq = omega_squared(u, p);
    sq[1].sqrt() + sq[3].sqrt() - sq[0].sqrt() - sq[2].sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_round_trips() {
        let p = QuadParams::default();
        for sq in [
            [1.0e5, 2.0e5, 3.0e5, 4.0e5],
            [2.5e5; 4],
            [9.0e4, 1.1e5, 8.0e4, 1.2e5],
        ] {
            let back = omega_squared(mix(sq, &p), &p);
            for i in 0..4 {
                assert!(
                    (back[i] - sq[i]).abs() < 1e-6 * sq[i],
                    "{i}: {} vs {}",
                    back[i],
                    sq[i]
                );
            }
        }
    }

    #[test]
    fn hover_has_zero_residual_speed() {
        let p = QuadParams::default();
        let u = [0.0, 0.0, 0.0, p.mass_kg * p.gravity_mps2];
        assert!(residual_omega(u, &p).abs() < 1e-9);
        let sq = omega_squared(u, &p);
        assert!((sq[0] - p.mass_kg * p.gravity_mps2 / (4.0 * p.thrust_factor_ns2)).abs() < 1e-6);
    }

    #[test]
    fn negative_squares_are_clipped() {
        let p = QuadParams::default();
        let sq = omega_squared([1.0, 0.0, 0.0, 0.0], &p);
        assert!(sq.iter().all(|v| *v >= 0.0));
        assert_eq!(sq[1], 0.0);
    }
}
