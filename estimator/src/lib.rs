//! Attitude-rate estimators for the quadrotor pipeline.
//!
//! * [`EstimatorKind::Smo`]: the super-twisting sliding mode observer of paper
//!   eq (6)-(8), as corrected by docs/decisions.md §2 (O1: error sign
//!   `E = o - x_hat`; O2: Levant gains and a `sat(E/delta)` boundary layer;
//!   O3: optionally linear inside the layer, [`SmoInner`]),
//!   discretised with explicit Euler at the control period.
//! * [`EstimatorKind::Fd`]: backward finite differences of the measured angles
//!   (the paper's "conventional SMC without observer").
//! * [`EstimatorKind::Gyro`]: measured angles and gyro rates passed through.
//!
//! Tick order (docs/decisions.md E1): [`Estimator::correct`] with the new
//! measurement, then the control law, then [`Estimator::propagate`] with that
//! tick's input `u`. Both are pure, allocation-free and never panic.

#![warn(missing_docs)]

pub mod job;

use quad_common::mixing::residual_omega;
use quad_common::validate::{non_negative, positive};
use quad_common::{Coeffs, ConfigError, Estimate, Measurement, QuadParams};
use serde::{Deserialize, Serialize};

/// Which estimator runs (chosen separately from [`EstimatorConfig`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// Sliding mode observer, eq (6)-(8) with docs/decisions.md O1-O3, E1.
    #[default]
    Smo,
    /// Backward finite differences of the measured angles.
    Fd,
    /// Gyro rates passed through.
    Gyro,
}

/// Shape of the SMO corrections inside the boundary layer `|E| < delta`
/// (docs/decisions.md O3); outside the layer both are the power law of O2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SmoInner {
    /// O2 as written: `k1 |E|^(2/3) E/delta`, `k2 |E|^(1/3) E/delta`,
    /// `k3 E/delta`. The first two vanish faster than linearly, which
    /// leaves a limit cycle of about 0.27 delta in angle, 0.02 rad/s in rate.
    #[default]
    Power,
    /// O3: `k1 delta^(2/3) E/delta`, `k2 delta^(1/3) E/delta`, `k3 E/delta`:
    /// linear inside the layer, continuous at its edge.
    Linear,
}

impl SmoInner {
    fn is_power(&self) -> bool {
        *self == SmoInner::Power
    }
}

/// Gains of the sliding mode observer (docs/decisions.md O2).
///
/// Levant's second-order differentiator: `k1 = 2 L^(1/3)`, `k2 = 2.12 L^(2/3)`,
/// `k3 = 1.1 L`, unless overridden individually.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoConfig {
    /// Levant constant `L` \[rad/s^3\]: bound on the derivative of the unknown
    /// angular acceleration the observer can track. Default 50.
    pub l: f64,
    /// Width `delta` \[rad\] of the boundary layer in `sat(E/delta)`. Default 1e-3.
    pub delta_rad: f64,
    /// Override of `k1` \[rad^(1/3)/s\]; default `2 L^(1/3)`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k1: Option<f64>,
    /// Override of `k2` \[rad^(2/3)/s^2\]; default `2.12 L^(2/3)`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k2: Option<f64>,
    /// Override of `k3` \[rad/s^3\]; default `1.1 L`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k3: Option<f64>,
    /// Corrections inside the boundary layer (docs/decisions.md O3): `power`
    /// (default, O2 as written) or `linear`. Not serialised when `power`, so
    /// configs written before O3 read and write the same.
    #[serde(skip_serializing_if = "SmoInner::is_power")]
    pub inner: SmoInner,
}

impl Default for SmoConfig {
    fn default() -> Self {
        Self {
            l: 50.0,
            delta_rad: 1e-3,
            k1: None,
            k2: None,
            k3: None,
            inner: SmoInner::Power,
        }
    }
}

impl SmoConfig {
    /// The gains `[k1, k2, k3]` actually used (overrides applied).
    pub fn gains(&self) -> [f64; 3] {
        let l = self.l;
        [
            self.k1.unwrap_or(2.0 * l.cbrt()),
            self.k2.unwrap_or(2.12 * l.cbrt() * l.cbrt()),
            self.k3.unwrap_or(1.1 * l),
        ]
    }

    /// Refuse meaningless gains, naming the field (`l`, `delta_rad`, `k1`..`k3`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("l", self.l)?;
        positive("delta_rad", self.delta_rad)?;
        if let Some(k) = self.k1 {
            non_negative("k1", k)?;
        }
        if let Some(k) = self.k2 {
            non_negative("k2", k)?;
        }
        if let Some(k) = self.k3 {
            non_negative("k3", k)?;
        }
        Ok(())
    }
}

/// Configuration of all estimators (the kind is chosen separately).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Sliding mode observer gains.
    pub smo: SmoConfig,
}

impl EstimatorConfig {
    /// Validate, naming the field by its dotted path (e.g. `smo.delta_rad`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.smo.validate().map_err(|e| e.within("smo"))
    }
}

/// The whole internal state of an [`Estimator`]: restoring it into an
/// estimator built with the same kind, config, params and `dt` resumes the
/// sequence bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EstimatorState {
    /// False until the first measurement has been seen.
    pub initialized: bool,
    /// SMO: estimated angles `x_hat_1,3,5` \[rad\]. FD: previous measured angles.
    pub angles: [f64; 3],
    /// Estimated rates `x_hat_2,4,6` \[rad/s\].
    pub rates: [f64; 3],
    /// SMO integral of the correction `w_j` \[rad/s^2\] (eq 7).
    pub w: [f64; 3],
    /// SMO corrections of the last `correct`: `z_a` \[rad/s\].
    pub z_a: [f64; 3],
    /// `z_b` \[rad/s^2\].
    pub z_b: [f64; 3],
    /// `z_c` \[rad/s^3\].
    pub z_c: [f64; 3],
}

/// One of the three estimators with its state. `Clone`, allocation-free.
#[derive(Debug, Clone)]
pub struct Estimator {
    kind: EstimatorKind,
    params: QuadParams,
    coeffs: Coeffs,
    /// `[k1, k2, k3]`.
    k: [f64; 3],
    delta_rad: f64,
    inner: SmoInner,
    dt_s: f64,
    state: EstimatorState,
}

/// `sat(s) = clamp(s, -1, 1)`; NaN passes through, never panics.
#[inline]
fn sat(s: f64) -> f64 {
    s.clamp(-1.0, 1.0)
}

/// SMO corrections of eq (7) (docs/decisions.md O1, O2) for an output error
/// `E = o - x_hat` \[rad\]: `(z_a, z_b, z_c) = (k1 |E|^(2/3), k2 |E|^(1/3), k3) * sat(E/delta)`.
#[inline]
pub fn smo_corrections(e: f64, k: [f64; 3], delta_rad: f64) -> (f64, f64, f64) {
    let s = sat(e / delta_rad);
    let c = e.abs().cbrt();
    (k[0] * c * c * s, k[1] * c * s, k[2] * s)
}

/// SMO corrections of eq (7) with the boundary-layer shape `inner`
/// (docs/decisions.md O3).
/// [`SmoInner::Power`] is [`smo_corrections`]; [`SmoInner::Linear`] replaces
/// `|E|^(2/3)`, `|E|^(1/3)` by `delta^(2/3)`, `delta^(1/3)` while
/// `|E| < delta`, so each correction is linear in `E` inside the layer and
/// equal to the power law at `|E| = delta`.
#[inline]
pub fn smo_corrections_with(
    e: f64,
    k: [f64; 3],
    delta_rad: f64,
    inner: SmoInner,
) -> (f64, f64, f64) {
    if inner == SmoInner::Linear && e.abs() < delta_rad {
        let s = e / delta_rad;
        let c = delta_rad.cbrt();
        return (k[0] * c * c * s, k[1] * c * s, k[2] * s);
    }
    smo_corrections(e, k, delta_rad)
}

impl Estimator {
    /// Build an estimator of `kind` for the control period `dt_s` \[s\].
    /// The config is expected to be validated; an invalid one does not panic.
    pub fn new(kind: EstimatorKind, cfg: &EstimatorConfig, params: &QuadParams, dt_s: f64) -> Self {
        Self {
            kind,
            params: *params,
            coeffs: params.coeffs(),
            k: cfg.smo.gains(),
            delta_rad: cfg.smo.delta_rad,
            inner: cfg.smo.inner,
            dt_s,
            state: EstimatorState::default(),
        }
    }

    /// The kind this estimator was built with.
    pub fn kind(&self) -> EstimatorKind {
        self.kind
    }

    /// Copy of the internal state.
    pub fn snapshot(&self) -> EstimatorState {
        self.state
    }

    /// Replace the internal state (e.g. in a restarted process).
    pub fn restore(&mut self, state: EstimatorState) {
        self.state = state;
    }

    /// Correct with the tick's measurement and return the estimate used by
    /// the controller at this tick.
    ///
    /// * SMO (eq 7, 8; docs/decisions.md O1-O3, E1): `E = o - x_hat`, corrections
    ///   `z_a, z_b, z_c`; `angle_dot = rate_hat + z_a`, `accel_corr = w + z_b`.
    ///   The first call initialises `x_hat = o`, `rate_hat = w = 0`.
    /// * FD: `rates = (o_k - o_{k-1})/dt` (0 at the first tick).
    /// * Gyro: `rates = gyro`.
    ///
    /// Position and velocity are copied from the measurement (eq 8).
    pub fn correct(&mut self, m: &Measurement) -> Estimate {
        let st = &mut self.state;
        let mut est = Estimate {
            pos: m.pos,
            vel: m.vel,
            ..Estimate::default()
        };
        match self.kind {
            EstimatorKind::Smo => {
                if !st.initialized {
                    st.angles = m.angles;
                    st.rates = [0.0; 3];
                    st.w = [0.0; 3];
                    st.initialized = true;
                }
                for j in 0..3 {
                    let (za, zb, zc) = smo_corrections_with(
                        m.angles[j] - st.angles[j],
                        self.k,
                        self.delta_rad,
                        self.inner,
                    );
                    st.z_a[j] = za;
                    st.z_b[j] = zb;
                    st.z_c[j] = zc;
                    est.angle_dot[j] = st.rates[j] + za;
                    est.accel_corr[j] = st.w[j] + zb;
                }
                est.angles = st.angles;
                est.rates = st.rates;
            }
            EstimatorKind::Fd => {
                if st.initialized && self.dt_s > 0.0 {
                    for j in 0..3 {
                        st.rates[j] = (m.angles[j] - st.angles[j]) / self.dt_s;
                    }
                } else {
                    st.rates = [0.0; 3];
                }
                st.angles = m.angles;
                st.initialized = true;
                est.angles = m.angles;
                est.rates = st.rates;
                est.angle_dot = st.rates;
            }
            EstimatorKind::Gyro => {
                st.angles = m.angles;
                st.rates = m.gyro;
                st.initialized = true;
                est.angles = m.angles;
                est.rates = m.gyro;
                est.angle_dot = m.gyro;
            }
        }
        est
    }

    /// Propagate the observer over one control period with the tick's input
    /// `u = [u1, u2, u3, u4]` \[N\] (zero-order hold), explicit Euler
    /// (eq 7, 8; docs/decisions.md E1):
    ///
    /// `x_hat' = rate_hat + z_a`, `rate_hat' = f(rate_hat, u, Omega) + w + z_b`,
    /// `w' = z_c`, with `f` = [`Coeffs::angular_accel`] (eq 5 without
    /// disturbance) and `Omega = residual_omega(u)` (eq 2).
    /// No-op for FD and Gyro, and before the first `correct`.
    pub fn propagate(&mut self, u: [f64; 4]) {
        if self.kind != EstimatorKind::Smo || !self.state.initialized {
            return;
        }
        self.propagate_with_omega(u, residual_omega(u, &self.params));
    }

    /// [`Estimator::propagate`] with `omega = residual_omega(u, params)` of
    /// this estimator's params already computed by the caller (the in-process
    /// flight has it from the controller): the same bits.
    #[allow(clippy::needless_range_loop)]
    pub fn propagate_with_omega(&mut self, u: [f64; 4], omega: f64) {
        if self.kind != EstimatorKind::Smo || !self.state.initialized {
            return;
        }
        let st = &mut self.state;
        let acc = self.coeffs.angular_accel(st.rates, u, omega);
        let dt = self.dt_s;
        for j in 0..3 {
            st.angles[j] += dt * (st.rates[j] + st.z_a[j]);
            st.rates[j] += dt * (acc[j] + st.w[j] + st.z_b[j]);
            st.w[j] += dt * st.z_c[j];
        }
    }
}

#[cfg(test)]
mod tests;
