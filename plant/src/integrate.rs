//! One-tick integrators (docs/decisions.md I1).
//!
//! The paper integrates with MATLAB ODE45, i.e. adaptive Dormand-Prince 5(4).
//! The project offers that ([`dopri5_step`]) and one fixed classical RK4 step
//! per tick ([`rk4_step`]). Both take an autonomous right-hand side `f(x)`:
//! the zero-order hold of `u`, `Omega` and the disturbance over the tick is by
//! construction, since the closure captures the held values.
//!
//! Both are generic over the state dimension `N` and never allocate.

use nalgebra::SVector;
use quad_common::{validate, ConfigError};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Which integrator advances the plant over one control tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorKind {
    /// One classical fourth-order Runge-Kutta step of length `dt` per tick.
    Rk4,
    /// Adaptive Dormand-Prince 5(4) (as ODE45) over exactly one tick.
    #[default]
    Dopri5,
}

/// Integrator settings (TOML section `integrator`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorConfig {
    /// `"rk4"` or `"dopri5"` (default `"dopri5"`, the paper's ODE45).
    pub kind: IntegratorKind,
    /// Relative tolerance of Dormand-Prince \[1\] (default 1e-10). Unused by RK4.
    pub rtol: f64,
    /// Absolute tolerance of Dormand-Prince, in the units of each state
    /// component (rad, rad/s, m, m/s) (default 1e-12). Unused by RK4.
    pub atol: f64,
    /// Maximum number of Dormand-Prince substeps (accepted + rejected) per
    /// tick before giving up with [`IntegrateError::TooManySubsteps`] (default 10000).
    pub max_substeps: u32,
}

impl Default for IntegratorConfig {
    fn default() -> Self {
        Self {
            kind: IntegratorKind::Dopri5,
            rtol: 1e-10,
            atol: 1e-12,
            max_substeps: 10_000,
        }
    }
}

impl IntegratorConfig {
    /// Refuse non-positive tolerances and a zero substep limit, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        validate::positive("rtol", self.rtol)?;
        validate::positive("atol", self.atol)?;
        if self.max_substeps == 0 {
            return Err(ConfigError::new("max_substeps", "must be >= 1, got 0"));
        }
        Ok(())
    }
}

/// Substep counts of one Dormand-Prince tick (RK4 reports one accepted step).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepStats {
    /// Accepted substeps.
    pub accepted: u32,
    /// Rejected substeps (error norm > 1).
    pub rejected: u32,
}

/// Why an integration over one tick failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IntegrateError {
    /// More than `limit` substeps were needed (stiff or exploding dynamics).
    TooManySubsteps {
        /// The substep limit.
        limit: u32,
        /// How far into the tick the integration stopped \[s\].
        t_into_tick_s: f64,
    },
    /// The step size fell below `1e-12 dt` \[s\].
    StepTooSmall {
        /// The step size it fell to \[s\].
        h_s: f64,
        /// How far into the tick the integration stopped \[s\].
        t_into_tick_s: f64,
    },
    /// The right-hand side or the trial solution became non-finite.
    NonFinite {
        /// How far into the tick the integration stopped \[s\].
        t_into_tick_s: f64,
    },
    /// The tick length was not finite and positive \[s\].
    BadTick {
        /// The tick length asked for \[s\].
        dt_s: f64,
    },
}

impl fmt::Display for IntegrateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::TooManySubsteps { limit, t_into_tick_s } => write!(
                f,
                "dopri5 needed more than {limit} substeps (stopped {t_into_tick_s:e} s into the tick)"
            ),
            Self::StepTooSmall { h_s, t_into_tick_s } => write!(
                f,
                "dopri5 step size underflow: h = {h_s:e} s at {t_into_tick_s:e} s into the tick"
            ),
            Self::NonFinite { t_into_tick_s } => {
                write!(f, "non-finite derivative or state {t_into_tick_s:e} s into the tick")
            }
            Self::BadTick { dt_s } => write!(f, "tick length must be finite and > 0, got {dt_s} s"),
        }
    }
}

impl std::error::Error for IntegrateError {}

/// One classical fourth-order Runge-Kutta step of length `h` \[s\] for the
/// autonomous ODE `x' = f(x)`. Local error `O(h^5)`, global `O(h^4)`.
/// The alternative integrator of docs/decisions.md I1 (`kind = "rk4"`).
#[inline]
pub fn rk4_step<const N: usize, F>(mut f: F, x: &SVector<f64, N>, h: f64) -> SVector<f64, N>
where
    F: FnMut(&SVector<f64, N>) -> SVector<f64, N>,
{
    let k1 = f(x);
    let k2 = f(&(x + k1 * (0.5 * h)));
    let k3 = f(&(x + k2 * (0.5 * h)));
    let k4 = f(&(x + k3 * h));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

// Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Norsett, Wanner I, II.5).
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
// Fifth-order weights (also row 7 of A: FSAL).
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Fifth minus embedded fourth-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Step-size controller: safety factor on `err^(-1/5)`.
const SAFETY: f64 = 0.9;
/// Smallest step-size change factor.
const FAC_MIN: f64 = 0.2;
/// Largest step-size change factor (1 right after a rejection).
const FAC_MAX: f64 = 5.0;

/// One Dormand-Prince trial step of length `h` from `x` with `k1 = f(x)`.
/// Returns the fifth-order solution, the error estimate (5th minus 4th) and
/// `k7 = f(x_new)` (first stage of the next step: FSAL).
///
/// Each stage's argument is one loop over the components, no vector
/// temporaries (the sweep's per-tick cost). Per component the
/// operations and their order are those of the vector expressions they
/// replace, `x + (k1 a1 + k2 a2 + ...) h` summed left to right, so the bits
/// are the same (Rust never contracts `a * b + c` into an FMA).
/// `#[inline(always)]`, as [`error_norm`]: with `#[inline]` alone the
/// inliner may leave them out of [`crate::Plant::advance`]'s AVX2 build,
/// and a tick costs 90 instructions more (callgrind).
#[inline(always)]
fn dopri5_trial<const N: usize, F>(
    f: &mut F,
    x: &SVector<f64, N>,
    k1: &SVector<f64, N>,
    h: f64,
) -> (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>)
where
    F: FnMut(&SVector<f64, N>) -> SVector<f64, N>,
{
    let mut s = SVector::<f64, N>::zeros();
    let h21 = h * A21;
    for i in 0..N {
        s[i] = x[i] + k1[i] * h21;
    }
    let k2 = f(&s);
    for i in 0..N {
        s[i] = x[i] + (k1[i] * A31 + k2[i] * A32) * h;
    }
    let k3 = f(&s);
    for i in 0..N {
        s[i] = x[i] + (k1[i] * A41 + k2[i] * A42 + k3[i] * A43) * h;
    }
    let k4 = f(&s);
    for i in 0..N {
        s[i] = x[i] + (k1[i] * A51 + k2[i] * A52 + k3[i] * A53 + k4[i] * A54) * h;
    }
    let k5 = f(&s);
    for i in 0..N {
        s[i] = x[i] + (k1[i] * A61 + k2[i] * A62 + k3[i] * A63 + k4[i] * A64 + k5[i] * A65) * h;
    }
    let k6 = f(&s);
    let mut y = SVector::<f64, N>::zeros();
    for i in 0..N {
        y[i] = x[i] + (k1[i] * B1 + k3[i] * B3 + k4[i] * B4 + k5[i] * B5 + k6[i] * B6) * h;
    }
    let k7 = f(&y);
    let mut err = SVector::<f64, N>::zeros();
    for i in 0..N {
        err[i] = (k1[i] * E1 + k3[i] * E3 + k4[i] * E4 + k5[i] * E5 + k6[i] * E6 + k7[i] * E7) * h;
    }
    (y, err, k7)
}

/// Standard RMS error norm `sqrt(mean((e_i / (atol + rtol max(|x_i|, |y_i|)))^2))`.
#[inline(always)]
fn error_norm<const N: usize>(
    e: &SVector<f64, N>,
    x: &SVector<f64, N>,
    y: &SVector<f64, N>,
    rtol: f64,
    atol: f64,
) -> f64 {
    let mut s = 0.0;
    for i in 0..N {
        let sc = atol + rtol * x[i].abs().max(y[i].abs());
        let r = e[i] / sc;
        s += r * r;
    }
    (s / N as f64).sqrt()
}

/// Integrate the autonomous ODE `x' = f(x)` over exactly one tick of length
/// `dt` \[s\] with adaptive Dormand-Prince 5(4) (FSAL), like MATLAB ODE45:
/// the default integrator of docs/decisions.md I1.
///
/// The first trial substep is the whole tick; each substep is accepted when
/// the RMS error norm with `rtol`, `atol` of `cfg` is `<= 1`. The next step is
/// `h * clamp(0.9 err^(-1/5), 0.2, 5)` (upper factor 1 right after a
/// rejection); the last substep is clipped to land on `dt` exactly. `cfg.kind`
/// is ignored. Returns the state at the end of the tick and the substep counts.
///
/// `#[inline(always)]`: inlined into [`crate::Plant::advance`]'s AVX2 build
/// its stages run in 256-bit registers.
#[inline(always)]
pub fn dopri5_step<const N: usize, F>(
    mut f: F,
    x: &SVector<f64, N>,
    dt: f64,
    cfg: &IntegratorConfig,
) -> Result<(SVector<f64, N>, StepStats), IntegrateError>
where
    F: FnMut(&SVector<f64, N>) -> SVector<f64, N>,
{
    if !(dt.is_finite() && dt > 0.0) {
        return Err(IntegrateError::BadTick { dt_s: dt });
    }
    let mut stats = StepStats::default();
    let mut t = 0.0_f64;
    let mut y = *x;
    let mut k1 = f(&y);
    let mut h = dt;
    let mut just_rejected = false;
    let h_min = 1e-12 * dt;
    loop {
        if stats.accepted + stats.rejected >= cfg.max_substeps {
            return Err(IntegrateError::TooManySubsteps {
                limit: cfg.max_substeps,
                t_into_tick_s: t,
            });
        }
        // Clip onto the end of the tick (and avoid leaving a sliver).
        let last = t + 1.01 * h >= dt;
        if last {
            h = dt - t;
        }
        let (y_new, e, k7) = dopri5_trial(&mut f, &y, &k1, h);
        let err = error_norm(&e, &y, &y_new, cfg.rtol, cfg.atol);
        if !err.is_finite() || !y_new.iter().all(|v| v.is_finite()) {
            return Err(IntegrateError::NonFinite { t_into_tick_s: t });
        }
        if err <= 1.0 {
            stats.accepted += 1;
            y = y_new;
            k1 = k7; // FSAL
            if last {
                return Ok((y, stats));
            }
            t += h;
            let fac_max = if just_rejected { 1.0 } else { FAC_MAX };
            let fac = if err == 0.0 {
                fac_max
            } else {
                (SAFETY * err.powf(-0.2)).clamp(FAC_MIN, fac_max)
            };
            h *= fac;
            just_rejected = false;
        } else {
            stats.rejected += 1;
            h *= (SAFETY * err.powf(-0.2)).clamp(FAC_MIN, 1.0);
            just_rejected = true;
        }
        if h < h_min {
            return Err(IntegrateError::StepTooSmall {
                h_s: h,
                t_into_tick_s: t,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// Harmonic oscillator x'' = -x, exact solution (cos t, -sin t) from (1, 0).
    fn osc(x: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(x[1], -x[0])
    }

    fn global_error(
        t_end: f64,
        n: usize,
        mut step: impl FnMut(&Vector2<f64>, f64) -> Vector2<f64>,
    ) -> f64 {
        let h = t_end / n as f64;
        let mut x = Vector2::new(1.0, 0.0);
        for _ in 0..n {
            x = step(&x, h);
        }
        (x - Vector2::new(t_end.cos(), -t_end.sin())).norm()
    }

    #[test]
    fn rk4_is_fourth_order() {
        let e1 = global_error(10.0, 100, |x, h| rk4_step(osc, x, h));
        let e2 = global_error(10.0, 200, |x, h| rk4_step(osc, x, h));
        let order = (e1 / e2).log2();
        eprintln!("RK4 observed order {order:.3}");
        assert!(
            (3.7..=4.4).contains(&order),
            "observed RK4 order {order} (errors {e1:e}, {e2:e})"
        );
    }

    /// Fixed-step fifth-order Dormand-Prince solution (no step control).
    #[test]
    fn dopri5_fixed_step_is_fifth_order() {
        let step = |x: &Vector2<f64>, h: f64| {
            let mut f = osc;
            let k1 = f(x);
            dopri5_trial(&mut f, x, &k1, h).0
        };
        let e1 = global_error(10.0, 50, step);
        let e2 = global_error(10.0, 100, step);
        let order = (e1 / e2).log2();
        eprintln!("DP5 fixed-step observed order {order:.3}");
        assert!(
            (4.6..=5.6).contains(&order),
            "observed DP5 order {order} (errors {e1:e}, {e2:e})"
        );
    }

    /// The embedded error estimate is a local error of order 5 (ratio ~ 2^5).
    #[test]
    fn dopri5_error_estimate_scales_as_h5() {
        let x = Vector2::new(1.0, 0.0);
        let mut f = osc;
        let k1 = f(&x);
        let a = dopri5_trial(&mut f, &x, &k1, 0.1).1.norm();
        let b = dopri5_trial(&mut f, &x, &k1, 0.05).1.norm();
        let order = (a / b).log2();
        assert!((4.6..=5.6).contains(&order), "estimate order {order}");
    }

    #[test]
    fn dopri5_adaptive_meets_tolerance_and_lands_on_dt() {
        let x = Vector2::new(1.0, 0.0);
        for (rtol, atol) in [(1e-6, 1e-8), (1e-10, 1e-12)] {
            let cfg = IntegratorConfig {
                rtol,
                atol,
                ..Default::default()
            };
            let (y, st) = dopri5_step(osc, &x, 2.0, &cfg).unwrap();
            let e = (y - Vector2::new(2.0f64.cos(), -2.0f64.sin())).norm();
            assert!(e < 100.0 * rtol, "rtol {rtol}: error {e:e}");
            assert!(st.accepted > 1, "a 2 s tick needs substeps at rtol {rtol}");
        }
        // Tighter tolerance needs more substeps.
        let loose = dopri5_step(
            osc,
            &x,
            2.0,
            &IntegratorConfig {
                rtol: 1e-6,
                atol: 1e-8,
                ..Default::default()
            },
        )
        .unwrap()
        .1;
        let tight = dopri5_step(osc, &x, 2.0, &IntegratorConfig::default())
            .unwrap()
            .1;
        assert!(tight.accepted > loose.accepted);
        // x' = 1: the end time is exact iff the substeps sum to dt exactly.
        let (y, _) = dopri5_step(
            |_x: &SVector<f64, 1>| SVector::<f64, 1>::new(1.0),
            &SVector::<f64, 1>::new(0.0),
            0.7,
            &cfg_tight(),
        )
        .unwrap();
        assert!((y[0] - 0.7).abs() < 1e-15);
    }

    fn cfg_tight() -> IntegratorConfig {
        IntegratorConfig::default()
    }

    #[test]
    fn dopri5_errors_instead_of_looping() {
        let x = SVector::<f64, 1>::new(1.0);
        let cfg = IntegratorConfig {
            max_substeps: 5,
            ..Default::default()
        };
        // x' = x^2 blows up at t = 1; a 2 s tick cannot be integrated.
        let r = dopri5_step(|x: &SVector<f64, 1>| x.component_mul(x), &x, 2.0, &cfg);
        assert!(
            matches!(r, Err(IntegrateError::TooManySubsteps { limit: 5, .. })),
            "{r:?}"
        );
        let r = dopri5_step(
            |_x: &SVector<f64, 1>| SVector::<f64, 1>::new(f64::NAN),
            &x,
            1e-3,
            &cfg,
        );
        assert!(matches!(r, Err(IntegrateError::NonFinite { .. })), "{r:?}");
        let r = dopri5_step(osc_1, &x, 0.0, &cfg);
        assert!(matches!(r, Err(IntegrateError::BadTick { .. })));
    }

    fn osc_1(x: &SVector<f64, 1>) -> SVector<f64, 1> {
        -x
    }

    #[test]
    fn config_validation_and_serde_names() {
        use serde::de::{value::Error, IntoDeserializer};
        assert!(IntegratorConfig::default().validate().is_ok());
        let e = IntegratorConfig {
            rtol: 0.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "rtol");
        let e = IntegratorConfig {
            atol: f64::NAN,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "atol");
        let e = IntegratorConfig {
            max_substeps: 0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "max_substeps");
        let k: Result<IntegratorKind, Error> =
            IntegratorKind::deserialize("rk4".into_deserializer());
        assert_eq!(k.unwrap(), IntegratorKind::Rk4);
        let k: Result<IntegratorKind, Error> =
            IntegratorKind::deserialize("dopri5".into_deserializer());
        assert_eq!(k.unwrap(), IntegratorKind::Dopri5);
        let k: Result<IntegratorKind, Error> =
            IntegratorKind::deserialize("RK4".into_deserializer());
        assert!(k.is_err());
    }
}
