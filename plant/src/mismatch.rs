//! Model error: the real vehicle differs from the model the estimator and
//! the controller are built with (`plant.params`). The factors here scale
//! the parameters the plant itself integrates (eq 1-5) and mixes with
//! (eq 2); `plant.params` stays the nominal model. All factors are 1 by
//! default, which leaves the plant exactly the nominal model (bit for bit:
//! the true parameters are then the nominal ones, not products with 1.0
//! recomputed, see [`Mismatch::apply`]).

use quad_common::{validate, ConfigError, QuadParams};
use serde::{Deserialize, Serialize};

/// Multiplicative factors on the true parameters (TOML section `plant.mismatch`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mismatch {
    /// True mass over nominal `mass_kg`.
    pub mass: f64,
    /// True lever arm over nominal `arm_m`.
    pub arm: f64,
    /// True `Ix` over nominal `ix_kgm2`.
    pub ix: f64,
    /// True `Iy` over nominal `iy_kgm2`.
    pub iy: f64,
    /// True `Iz` over nominal `iz_kgm2`.
    pub iz: f64,
    /// True thrust factor over nominal `thrust_factor_ns2`.
    pub thrust_factor: f64,
    /// True drag torque coefficient over nominal `drag_torque_nms2`.
    pub drag_torque: f64,
}

impl Default for Mismatch {
    fn default() -> Self {
        Self {
            mass: 1.0,
            arm: 1.0,
            ix: 1.0,
            iy: 1.0,
            iz: 1.0,
            thrust_factor: 1.0,
            drag_torque: 1.0,
        }
    }
}

impl Mismatch {
    /// All factors 1: the plant is the nominal model.
    pub fn is_nominal(&self) -> bool {
        *self == Self::default()
    }

    /// The true parameters of a plant whose model is `nominal`.
    pub fn apply(&self, nominal: &QuadParams) -> QuadParams {
        if self.is_nominal() {
            return *nominal;
        }
        QuadParams {
            mass_kg: nominal.mass_kg * self.mass,
            arm_m: nominal.arm_m * self.arm,
            ix_kgm2: nominal.ix_kgm2 * self.ix,
            iy_kgm2: nominal.iy_kgm2 * self.iy,
            iz_kgm2: nominal.iz_kgm2 * self.iz,
            thrust_factor_ns2: nominal.thrust_factor_ns2 * self.thrust_factor,
            drag_torque_nms2: nominal.drag_torque_nms2 * self.drag_torque,
            ..*nominal
        }
    }

    /// Every factor finite and positive; names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        validate::positive("mass", self.mass)?;
        validate::positive("arm", self.arm)?;
        validate::positive("ix", self.ix)?;
        validate::positive("iy", self.iy)?;
        validate::positive("iz", self.iz)?;
        validate::positive("thrust_factor", self.thrust_factor)?;
        validate::positive("drag_torque", self.drag_torque)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_is_the_model_and_factors_scale_the_truth() {
        let p = QuadParams::default();
        assert_eq!(Mismatch::default().apply(&p), p);
        let m = Mismatch {
            mass: 1.3,
            iz: 0.7,
            ..Mismatch::default()
        };
        let t = m.apply(&p);
        assert_eq!(t.mass_kg, p.mass_kg * 1.3);
        assert_eq!(t.iz_kgm2, p.iz_kgm2 * 0.7);
        assert_eq!(t.ix_kgm2, p.ix_kgm2);
        let bad = Mismatch {
            arm: 0.0,
            ..Mismatch::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "arm");
    }
}
