//! Physical parameters (paper Table 1, docs/decisions.md §1) and the
//! coefficients of eq (4).

use serde::{Deserialize, Serialize};

use crate::validate::{self, ConfigError};

/// Physical parameters of the quadrotor. SI units throughout.
///
/// Defaults are paper Table 1 with docs/decisions.md P3 (`Jr` exponent restored)
/// and P4 (inertias in kg m^2), plus the chosen rotor constants of R1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadParams {
    /// Mass `m` \[kg\].
    pub mass_kg: f64,
    /// Lever arm `l` \[m\].
    pub arm_m: f64,
    /// Body inertia about x, `Ix` \[kg m^2\].
    pub ix_kgm2: f64,
    /// Body inertia about y, `Iy` \[kg m^2\].
    pub iy_kgm2: f64,
    /// Body inertia about z, `Iz` \[kg m^2\].
    pub iz_kgm2: f64,
    /// Rotor inertia `Jr` \[kg m^2\]. docs/decisions.md P3: 1.4193e-5 (the paper prints 1.4193).
    pub jr_kgm2: f64,
    /// Gravity `g` \[m/s^2\].
    pub gravity_mps2: f64,
    /// Thrust factor `t` of eq (2) \[N s^2\] (chosen, docs/decisions.md R1).
    pub thrust_factor_ns2: f64,
    /// Rotor drag torque coefficient \[N m s^2\]; the `d` of eq (2) is this over `l` (P5).
    pub drag_torque_nms2: f64,
    /// Paper-literal switch for P2: `true` gives both gyroscopic terms a `+` sign
    /// (`s_p = +1`) as printed; the default `false` gives `s_p = -1`.
    pub paper_literal_gyro_sign: bool,
    /// Paper-literal switch for P3: `true` uses `Jr = 1.4193` as printed in Table 1.
    pub paper_literal_jr: bool,
}

/// The rotor inertia printed in paper Table 1 (docs/decisions.md P3).
pub const PAPER_LITERAL_JR: f64 = 1.4193;

impl Default for QuadParams {
    fn default() -> Self {
        Self {
            mass_kg: 0.23,
            arm_m: 0.215,
            ix_kgm2: 5.136e-3,
            iy_kgm2: 5.136e-3,
            iz_kgm2: 1.0616e-2,
            jr_kgm2: 1.4193e-5,
            gravity_mps2: 9.8,
            thrust_factor_ns2: 2.98e-6,
            drag_torque_nms2: 1.14e-7,
            paper_literal_gyro_sign: false,
            paper_literal_jr: false,
        }
    }
}

impl QuadParams {
    /// Refuse physically meaningless values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        validate::positive("mass_kg", self.mass_kg)?;
        validate::positive("arm_m", self.arm_m)?;
        validate::positive("ix_kgm2", self.ix_kgm2)?;
        validate::positive("iy_kgm2", self.iy_kgm2)?;
        validate::positive("iz_kgm2", self.iz_kgm2)?;
        validate::non_negative("jr_kgm2", self.jr_kgm2)?;
        validate::positive("gravity_mps2", self.gravity_mps2)?;
        validate::positive("thrust_factor_ns2", self.thrust_factor_ns2)?;
        validate::positive("drag_torque_nms2", self.drag_torque_nms2)?;
        Ok(())
    }

    /// Rotor inertia actually used \[kg m^2\] (P3 switch applied).
    pub fn jr_effective(&self) -> f64 {
        if self.paper_literal_jr {
            PAPER_LITERAL_JR
        } else {
            self.jr_kgm2
        }
    }

    /// The `d` of eq (2): drag torque coefficient over arm length (P5) \[N s^2\].
    pub fn drag_factor(&self) -> f64 {
        self.drag_torque_nms2 / self.arm_m
    }

    /// Coefficients of eq (4) with docs/decisions.md P1 and P2 applied (P3
    /// through [`QuadParams::jr_effective`], P5 in `c8`).
    pub fn coeffs(&self) -> Coeffs {
        let jr = self.jr_effective();
        Coeffs {
            c1: (self.iy_kgm2 - self.iz_kgm2) / self.ix_kgm2,
            c2: jr / self.ix_kgm2,
            // P1: (Iz - Ix)/Iy, not the (Ix - Iz)/Iy printed in eq (1).
            c3: (self.iz_kgm2 - self.ix_kgm2) / self.iy_kgm2,
            c4: jr / self.iy_kgm2,
            c5: (self.ix_kgm2 - self.iy_kgm2) / self.iz_kgm2,
            c6: self.arm_m / self.ix_kgm2,
            c7: self.arm_m / self.iy_kgm2,
            c8: self.arm_m / self.iz_kgm2,
            s_r: 1.0,
            // P2: the gyroscopic torque -w x (Jr Omega e_z) has opposite signs on roll and pitch.
            s_p: if self.paper_literal_gyro_sign {
                1.0
            } else {
                -1.0
            },
            m: self.mass_kg,
            g: self.gravity_mps2,
        }
    }
}

/// Coefficients of eq (4), with the gyroscopic signs of docs/decisions.md P2 and the
/// mass and gravity needed by eq (5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coeffs {
    /// `(Iy - Iz)/Ix` \[1\].
    pub c1: f64,
    /// `Jr/Ix` \[1\].
    pub c2: f64,
    /// `(Iz - Ix)/Iy` \[1\] (P1).
    pub c3: f64,
    /// `Jr/Iy` \[1\].
    pub c4: f64,
    /// `(Ix - Iy)/Iz` \[1\].
    pub c5: f64,
    /// `l/Ix` \[1/(kg m)\].
    pub c6: f64,
    /// `l/Iy` \[1/(kg m)\].
    pub c7: f64,
    /// `l/Iz` \[1/(kg m)\] (P5).
    pub c8: f64,
    /// Sign of the roll gyroscopic term (+1).
    pub s_r: f64,
    /// Sign of the pitch gyroscopic term (-1; +1 paper-literal, P2).
    pub s_p: f64,
    /// Mass \[kg\].
    pub m: f64,
    /// Gravity \[m/s^2\].
    pub g: f64,
}

impl Coeffs {
    /// Angular accelerations of eq (5) without disturbance \[rad/s^2\], from
    /// the rates `(phidot, thetadot, psidot)` \[rad/s\], the inputs `u1..u3` and
    /// the residual rotor speed `omega` \[rad/s\]. Shared by the plant and the
    /// observer's model term (docs/decisions.md §2), so that both use the same
    /// floating-point expression.
    #[inline]
    pub fn angular_accel(&self, rates: [f64; 3], u: [f64; 4], omega: f64) -> [f64; 3] {
        let [p, q, r] = rates;
        [
            self.c1 * q * r + self.s_r * self.c2 * q * omega + self.c6 * u[0],
            self.c3 * p * r + self.s_p * self.c4 * p * omega + self.c7 * u[1],
            self.c5 * p * q + self.c8 * u[2],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p1_pitch_coupling_follows_euler() {
        let p = QuadParams::default();
        let c = p.coeffs();
        assert!((c.c3 - (p.iz_kgm2 - p.ix_kgm2) / p.iy_kgm2).abs() < 1e-15);
        assert!(c.c3 > 0.0, "Iz > Ix makes c3 positive");
    }

    #[test]
    fn p2_p3_switches() {
        let mut p = QuadParams::default();
        assert_eq!(p.coeffs().s_p, -1.0);
        p.paper_literal_gyro_sign = true;
        assert_eq!(p.coeffs().s_p, 1.0);
        p.paper_literal_jr = true;
        assert!((p.coeffs().c2 - 1.4193 / p.ix_kgm2).abs() < 1e-9);
    }

    #[test]
    fn validation_names_the_field() {
        let mut p = QuadParams {
            mass_kg: -1.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "mass_kg");
        p.mass_kg = f64::NAN;
        assert!(p.validate().unwrap_err().reason.contains("finite"));
    }
}
