//! The sliding law shared by every channel (eq 9-12, 14, 16;
//! docs/decisions.md S1, S2, C1, C2) and the desired-angle mapping of
//! eq (20) (C4).

use quad_common::validate::{non_negative, positive};
use quad_common::ConfigError;
use serde::{Deserialize, Serialize};

/// `sat(s) = clamp(s, -1, 1)`, the saturation of eq (16) (with `s = sighat/beta`).
/// Never panics; NaN passes through.
#[inline]
pub fn sat(s: f64) -> f64 {
    s.clamp(-1.0, 1.0)
}

/// `clamp(v, lo, hi)` that never panics (also for `lo > hi` or NaN bounds).
#[inline]
pub(crate) fn clip(v: f64, lo: f64, hi: f64) -> f64 {
    v.max(lo).min(hi)
}

/// Gains of one channel's sliding law.
///
/// `Default` is the attitude/altitude set of docs/decisions.md G1 (`lambda = 2`,
/// `mu_a = mu_b = 30`, `beta = 0.5`, `q = 0.5`, `a = 4`); see
/// [`ChannelGains::x_default`] and [`ChannelGains::y_default`] for x, y.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelGains {
    /// Slope `lambda` of the surface `sigma = e' + lambda e` (eq 9) \[1/s\].
    pub lambda: f64,
    /// Switching gain `mu_a` of the reaching law (eq 14, 16) \[units of e/s^2\].
    pub mu_a: f64,
    /// Proportional gain `mu_b` of the reaching law \[1/s\].
    pub mu_b: f64,
    /// Boundary-layer width `beta` of `sat(sighat/beta)` \[units of e/s\].
    pub beta: f64,
    /// Height `q` of the nonlinear term `h` (eq 11) \[units of e/s\]; `q = 0` is the linear SMC.
    pub q: f64,
    /// Steepness `a` of `h(p) = (q cos theta_s/2) tanh(a p/2)` \[s/(units of e)\].
    pub a: f64,
}

impl Default for ChannelGains {
    fn default() -> Self {
        Self::attitude_default()
    }
}

impl ChannelGains {
    /// Attitude and altitude channels (docs/decisions.md G1: `lambda1..4 = 2`, `mu1..8 = 30`,
    /// chosen `beta = 0.5`, `q = 0.5`, `a = 4`, `k = 0.447`).
    pub const fn attitude_default() -> Self {
        Self {
            lambda: 2.0,
            mu_a: 30.0,
            mu_b: 30.0,
            beta: 0.5,
            q: 0.5,
            a: 4.0,
        }
    }

    /// x channel (`lambda_x = 0.3`, `mu9 = mu10 = 0.1`, chosen `beta = 0.2`, `q = 2`, `a = 1`).
    pub const fn x_default() -> Self {
        Self {
            lambda: 0.3,
            mu_a: 0.1,
            mu_b: 0.1,
            beta: 0.2,
            q: 2.0,
            a: 1.0,
        }
    }

    /// y channel (`lambda_y = 0.3`, `mu11 = 0.08`, `mu12 = 0.05`, chosen `beta = 0.2`, `q = 2`, `a = 1`).
    pub const fn y_default() -> Self {
        Self {
            lambda: 0.3,
            mu_a: 0.08,
            mu_b: 0.05,
            beta: 0.2,
            q: 2.0,
            a: 1.0,
        }
    }

    /// `theta_s = atan(1/lambda)` \[rad\], the rotation of eq (11), (12)
    /// (docs/decisions.md §3).
    pub fn theta_s(&self) -> f64 {
        (1.0 / self.lambda).atan()
    }

    /// `(sin theta_s, cos theta_s)` of [`ChannelGains::theta_s`].
    pub fn theta_s_sin_cos(&self) -> (f64, f64) {
        self.theta_s().sin_cos()
    }

    /// Stability number of the eq (11) surface, `k = q a cos(theta_s)/4` (docs/decisions.md S2).
    pub fn k(&self) -> f64 {
        self.q * self.a * self.theta_s().cos() / 4.0
    }

    /// Refuse meaningless gains (field names relative to the channel), and
    /// the unstable eq (11) surfaces `k >= 1` (docs/decisions.md S2) as field `q`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("lambda", self.lambda)?;
        non_negative("mu_a", self.mu_a)?;
        non_negative("mu_b", self.mu_b)?;
        positive("beta", self.beta)?;
        non_negative("q", self.q)?;
        positive("a", self.a)?;
        let k = self.k();
        if k.is_nan() || k >= 1.0 {
            return Err(ConfigError::new(
                "q",
                format!(
                    "gives k = q a cos(atan(1/lambda))/4 = {k:.4} (q = {}, a = {}, lambda = {}): \
                     the eq (11) surface is stable only for k < 1 (docs/decisions.md S2)",
                    self.q, self.a, self.lambda
                ),
            ));
        }
        Ok(())
    }
}

/// Which nonlinear surface the law slides on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Surface {
    /// Eq (11) (docs/decisions.md S1): `sighat = sigma - h(p)`. Default.
    #[default]
    Eq11,
    /// Paper-literal eq (12) as printed (docs/decisions.md S1):
    /// `sighat = p + q [gamma(a sin(theta_s) sigma) - 1/2]`, `gamma` the
    /// logistic function, i.e. `sighat = p + (q/2) tanh(a sin(theta_s) sigma/2)`:
    /// amplitude `q/2`, slope `a sin(theta_s)` on `sigma`. With `q = 0` it
    /// slides on `e' = e/lambda` (unstable); with `q > 0` it is only locally
    /// stable (diverges beyond `|e| > q lambda/2`). Exists to demonstrate the failure.
    PaperEq12,
}

/// One channel's sliding law, eq (9)-(12), (14), (16) (docs/decisions.md §4
/// "exact law", S1, S2, C1, C2).
///
/// Inputs: `e1` the error (state minus desired), `e2` the rate error, `v1`
/// the controller's value of `e1'` (for attitude `rate_hat + z_a`, eq 14).
/// Returns `(e2'_cmd, sighat)`: the commanded error acceleration that makes
/// the sliding variable obey the reaching law of eq (14), (16)
/// `sighat' = -mu_a sat(sighat/beta) - mu_b sighat`, solved exactly for
/// `e2'` (C2, no algebraic loop) with the `h'` sign following the surface (C1).
///
/// * [`Surface::Eq11`]: `sigma = e2 + lambda e1`, `p = e2 - e1/lambda`,
///   `h(p) = (q cos theta_s/2) tanh(a p/2)`, `h' = (q cos theta_s a/4)(1 - tanh^2(a p/2))`,
///   `sighat = sigma - h(p)`,
///   `e2'_cmd = [R - (lambda + h'/lambda) v1]/(1 - h')` (`h' <= k < 1`, S2).
/// * [`Surface::PaperEq12`] (eq 12 as printed): `h(sigma) = (q/2) tanh(a sin(theta_s) sigma/2)`
///   (`= q [gamma(a sin(theta_s) sigma) - 1/2]`), `h' = (q a sin(theta_s)/4)(1 - tanh^2(..))`,
///   `sighat = p + h(sigma)`,
///   `sighat' = e2'(1 + h'(sigma)) + e1'(lambda h'(sigma) - 1/lambda)`, so
///   `e2'_cmd = [R - (lambda h' - 1/lambda) v1]/(1 + h')` (`h' >= 0`).
#[inline]
pub fn sliding_law(g: &ChannelGains, surface: Surface, e1: f64, e2: f64, v1: f64) -> (f64, f64) {
    sliding_law_with(g, g.theta_s_sin_cos(), surface, e1, e2, v1)
}

/// [`sliding_law`] with `(sin theta_s, cos theta_s)` given (a controller
/// computes them once per channel, [`ChannelGains::theta_s_sin_cos`]: the
/// same bits as computing them in every call).
#[inline]
pub fn sliding_law_with(
    g: &ChannelGains,
    (ss, cs): (f64, f64),
    surface: Surface,
    e1: f64,
    e2: f64,
    v1: f64,
) -> (f64, f64) {
    let lambda = g.lambda;
    let sigma = e2 + lambda * e1;
    let p = e2 - e1 / lambda;
    let reach = |s: f64| -g.mu_a * sat(s / g.beta) - g.mu_b * s;
    match surface {
        Surface::Eq11 => {
            // Eq (11): h(p) = (q cos theta_s/2) tanh(a p/2).
            let half_height = 0.5 * g.q * cs;
            let slope = 0.25 * g.q * cs * g.a; // h' = slope (1 - tanh^2)
                                               // With q = 0 (SMC) h vanishes whatever t is: no tanh then (the same
                                               // command, but for the sign of an exactly zero sigma).
            let t = if g.q == 0.0 {
                0.0
            } else {
                (0.5 * g.a * p).tanh()
            };
            let hp = slope * (1.0 - t * t);
            let sighat = sigma - half_height * t;
            let cmd = (reach(sighat) - (lambda + hp / lambda) * v1) / (1.0 - hp);
            (cmd, sighat)
        }
        Surface::PaperEq12 => {
            // Eq (12) as printed: h(sigma) = q [gamma(a sin(theta_s) sigma) - 1/2]
            // = (q/2) tanh(a sin(theta_s) sigma/2).
            let a12 = g.a * ss;
            let half_height = 0.5 * g.q;
            let slope = 0.25 * g.q * a12; // h' = slope (1 - tanh^2)
            let t = (0.5 * a12 * sigma).tanh();
            let hp = slope * (1.0 - t * t);
            let sighat = p + half_height * t;
            let cmd = (reach(sighat) - (lambda * hp - 1.0 / lambda) * v1) / (1.0 + hp);
            (cmd, sighat)
        }
    }
}

/// Desired roll and pitch \[rad\] of eq (20) (docs/decisions.md §4 and C4, consistent with eq 4)
/// from the normalised horizontal thrust components `ux, uy` \[1\] and the yaw
/// `psi` \[rad\]:
/// `phi_d = asin(ux sin psi - uy cos psi)`,
/// `theta_d = asin((ux cos psi + uy sin psi)/sqrt(1 - (ux sin psi - uy cos psi)^2))`,
/// both asin arguments clipped to `+-sin_tilt` (C4: `sin(30 deg)`).
/// The clipped first argument is used inside the square root.
#[inline]
pub fn desired_angles(ux: f64, uy: f64, psi: f64, sin_tilt: f64) -> [f64; 2] {
    let (sp, cp) = psi.sin_cos();
    // max/min (not clamp): a NaN limit becomes 0 (no tilt) instead of no limit.
    #[allow(clippy::manual_clamp)]
    let s = sin_tilt.max(0.0).min(0.999_999);
    let a1 = clip(ux * sp - uy * cp, -s, s);
    let a2 = clip((ux * cp + uy * sp) / (1.0 - a1 * a1).sqrt(), -s, s);
    [a1.asin(), a2.asin()]
}

/// Wrap an angle to `[-pi, pi)` \[rad\].
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::PI;
    if (-PI..PI).contains(&a) {
        a
    } else {
        (a + PI).rem_euclid(2.0 * PI) - PI
    }
}
