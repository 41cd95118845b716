//! The continuous-time plant of paper eq (5) (docs/decisions.md §1).

use quad_common::{idx::*, Coeffs, State};

use crate::trig;

/// `(sin, cos)` of the angles `(phi, theta, psi)` of a state, for eq (4), (5).
pub type AngleTrig = [(f64, f64); 3];

/// sin and cos of the state's three angles: [`crate::trig::sin_cos3`], the
/// bits of the `libm` crate's (docs/decisions.md I1). `#[inline(always)]`,
/// like [`derivative`]: with the plant in one codegen unit the inliner would
/// otherwise keep it out of [`crate::Plant::advance`]'s AVX2 build.
#[inline(always)]
pub fn angle_trig(x: &State) -> AngleTrig {
    trig::sin_cos3([x[PHI], x[THETA], x[PSI]])
}

/// Time derivative of the state of eq (3), i.e. eq (5) with docs/decisions.md P1-P5.
///
/// * `x`: state `[phi, phidot, theta, thetadot, psi, psidot, z, zdot, X, Xdot, Y, Ydot]`
///   (rad, rad/s, m, m/s).
/// * `u`: `[u1, u2, u3, u4]`: differential thrusts \[N\], yaw input \[N\] (yaw torque
///   `l u3`, P5), total thrust \[N\].
/// * `omega`: residual rotor speed `Omega = O2 + O4 - O1 - O3` \[rad/s\] (eq 2).
/// * `d`: additive acceleration disturbance `[d_phi, d_theta, d_psi, d_z, d_x, d_y]`
///   (rad/s^2 for the angles, m/s^2 for z, X, Y; docs/decisions.md N1).
/// * `c`: coefficients of eq (4), from `QuadParams::coeffs()` (P1 `c3 = (Iz-Ix)/Iy`,
///   P2 signs `s_r = +1, s_p = -1`, P3 `Jr`, P5 `c8 = l/Iz`).
///
/// The laws, each from eq (5):
///
/// * angular (P1, P2, P5): `phi'' = c1 thetadot psidot + s_r c2 thetadot Omega + c6 u1 + d_phi`,
///   `theta'' = c3 phidot psidot + s_p c4 phidot Omega + c7 u2 + d_theta`,
///   `psi'' = c5 phidot thetadot + c8 u3 + d_psi`, evaluated by
///   [`Coeffs::angular_accel`] so that the observer's model term is the same
///   floating-point expression;
/// * altitude: `z'' = -g + cos phi cos theta u4/m + d_z`;
/// * position: `X'' = ux u4/m + d_x`, `Y'' = uy u4/m + d_y` with eq (4)
///   `ux = cos phi sin theta cos psi + sin phi sin psi`,
///   `uy = cos phi sin theta sin psi - sin phi cos psi`.
///
/// Pure and allocation free.
///
/// The sines and cosines are [`angle_trig`]'s (docs/decisions.md I1).
#[inline(always)]
pub fn derivative(x: &State, u: &[f64; 4], omega: f64, d: &[f64; 6], c: &Coeffs) -> State {
    derivative_with_trig(x, &angle_trig(x), u, omega, d, c)
}

/// [`derivative`] with `trig = angle_trig(x)` given.
#[inline(always)]
pub fn derivative_with_trig(
    x: &State,
    trig: &AngleTrig,
    u: &[f64; 4],
    omega: f64,
    d: &[f64; 6],
    c: &Coeffs,
) -> State {
    let rates = [x[PHIDOT], x[THETADOT], x[PSIDOT]];
    // Eq (5), angular part (P1, P2, P5 inside the coefficients).
    let ang = c.angular_accel(rates, *u, omega);
    let [(sphi, cphi), (sth, cth), (spsi, cpsi)] = *trig;
    // Eq (4).
    let ux = cphi * sth * cpsi + sphi * spsi;
    let uy = cphi * sth * spsi - sphi * cpsi;
    let thrust_acc = u[3] / c.m; // [m/s^2]

    let mut dx = State::zeros();
    dx[PHI] = rates[0];
    dx[PHIDOT] = ang[0] + d[0];
    dx[THETA] = rates[1];
    dx[THETADOT] = ang[1] + d[1];
    dx[PSI] = rates[2];
    dx[PSIDOT] = ang[2] + d[2];
    dx[Z] = x[ZDOT];
    dx[ZDOT] = -c.g + cphi * cth * thrust_acc + d[3];
    dx[X] = x[XDOT];
    dx[XDOT] = ux * thrust_acc + d[4];
    dx[Y] = x[YDOT];
    dx[YDOT] = uy * thrust_acc + d[5];
    dx
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_common::QuadParams;

    #[test]
    fn hover_is_an_equilibrium() {
        let p = QuadParams::default();
        let c = p.coeffs();
        let mut x = State::zeros();
        x[X] = 3.0;
        x[Y] = -2.0;
        x[Z] = 1.5;
        x[PSI] = 0.7; // yaw does not matter at level attitude
        let u = [0.0, 0.0, 0.0, p.mass_kg * p.gravity_mps2];
        let dx = derivative(&x, &u, 0.0, &[0.0; 6], &c);
        for i in 0..12 {
            assert!(dx[i].abs() < 1e-12, "component {i} = {}", dx[i]);
        }
    }

    #[test]
    fn gyroscopic_signs_p2() {
        let mut p = QuadParams::default();
        let mut x = State::zeros();
        x[PHIDOT] = 0.5;
        x[THETADOT] = 0.5;
        let u = [0.0, 0.0, 0.0, 2.0];
        let omega = 200.0;
        let dx = derivative(&x, &u, omega, &[0.0; 6], &p.coeffs());
        let c = p.coeffs();
        assert!((dx[PHIDOT] - c.c2 * 0.5 * omega).abs() < 1e-15);
        assert!((dx[THETADOT] + c.c4 * 0.5 * omega).abs() < 1e-15);
        assert!(
            dx[PHIDOT] > 0.0 && dx[THETADOT] < 0.0,
            "roll and pitch opposite"
        );
        p.paper_literal_gyro_sign = true;
        let dx = derivative(&x, &u, omega, &[0.0; 6], &p.coeffs());
        assert!(
            dx[PHIDOT] > 0.0 && dx[THETADOT] > 0.0,
            "paper-literal: both +"
        );
        assert!(
            (dx[PHIDOT] - dx[THETADOT]).abs() < 1e-15,
            "Ix = Iy: equal magnitudes"
        );
    }

    #[test]
    fn angular_part_is_coeffs_expression_plus_disturbance() {
        let p = QuadParams::default();
        let c = p.coeffs();
        let mut x = State::zeros();
        x[PHIDOT] = 0.3;
        x[THETADOT] = -0.2;
        x[PSIDOT] = 0.9;
        let u = [0.01, -0.02, 0.03, 2.0];
        let d = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        let dx = derivative(&x, &u, 55.0, &d, &c);
        let a = c.angular_accel([0.3, -0.2, 0.9], u, 55.0);
        assert_eq!(dx[PHIDOT], a[0] + 0.1);
        assert_eq!(dx[THETADOT], a[1] + 0.2);
        assert_eq!(dx[PSIDOT], a[2] + 0.3);
        assert_eq!(dx[PHI], 0.3);
        assert_eq!(dx[THETA], -0.2);
        assert_eq!(dx[PSI], 0.9);
        // P1: the pitch coupling uses (Iz - Ix)/Iy > 0 here.
        assert!(c.c3 > 0.0);
        assert_eq!(c.c8, p.arm_m / p.iz_kgm2);
    }

    #[test]
    fn translational_part_eq4() {
        let p = QuadParams::default();
        let c = p.coeffs();
        let mut x = State::zeros();
        x[THETA] = 0.2; // pitch forward, psi = 0: accelerates +X
        x[ZDOT] = 1.0;
        x[XDOT] = 2.0;
        x[YDOT] = 3.0;
        let u4 = 3.0;
        let d = [0.0, 0.0, 0.0, 0.1, 0.2, 0.3];
        let dx = derivative(&x, &[0.0, 0.0, 0.0, u4], 0.0, &d, &c);
        assert!((dx[XDOT] - (0.2f64.sin() * u4 / p.mass_kg + 0.2)).abs() < 1e-12);
        assert!((dx[YDOT] - 0.3).abs() < 1e-12);
        assert!((dx[ZDOT] - (-p.gravity_mps2 + 0.2f64.cos() * u4 / p.mass_kg + 0.1)).abs() < 1e-12);
        assert_eq!((dx[Z], dx[X], dx[Y]), (1.0, 2.0, 3.0));
        // Roll positive with psi = 0: uy = -sin phi, accelerates -Y.
        let mut x = State::zeros();
        x[PHI] = 0.2;
        let dx = derivative(&x, &[0.0, 0.0, 0.0, u4], 0.0, &[0.0; 6], &c);
        assert!((dx[YDOT] + 0.2f64.sin() * u4 / p.mass_kg).abs() < 1e-12);
        assert!(dx[XDOT].abs() < 1e-15);
    }
}
