//! Quadrotor plant of the paper (Lee et al. 2021, eq 1-5) as pure step
//! functions: docs/decisions.md §1 (model P1-P5, R1; integration I1), N1, N2 (noise).
//!
//! * [`dynamics::derivative`]: eq (5) with P1-P5.
//! * [`integrate`]: one fixed RK4 step or adaptive Dormand-Prince 5(4) per tick.
//! * [`noise`]: seeded disturbance and measurement noise on independent streams.
//! * [`trig`]: the sin and cos of eq (4), (5) (the `libm` crate's bits, I1).
//! * [`Plant`]: the three tied together, one control tick at a time.
//!
//! Nothing here allocates, reads a clock, or touches global state while
//! stepping; failures are returned as [`PlantError`].
//!
//! Tick ordering used by the simulator: `meas_k = plant.measure()`, the
//! estimator and controller compute `u_k`, then `plant.advance(u_k)`.

#![warn(missing_docs)]

pub mod dynamics;
pub mod integrate;
pub mod job;
pub mod mismatch;
pub mod noise;
pub mod trig;

use std::fmt;

use quad_common::{
    idx::*, mixing, validate, Coeffs, ConfigError, Measurement, QuadParams, State, STATE_NAMES,
};
use serde::{Deserialize, Serialize};

pub use integrate::{IntegrateError, IntegratorConfig, IntegratorKind, StepStats};
pub use mismatch::Mismatch;
pub use noise::{Noise, NoiseConfig, NoiseSnapshot};

/// Plant settings (TOML section `plant`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Physical parameters (Table 1 with P3, P4; paper-literal switches).
    pub params: QuadParams,
    /// Integrator over one tick.
    pub integrator: IntegratorConfig,
    /// Disturbance and measurement noise.
    pub noise: NoiseConfig,
    /// Initial state in eq (3) order (rad, rad/s, m, m/s). Default: all zero.
    pub initial_state: [f64; 12],
    /// Model error: factors from `params` (the model the estimator and the
    /// controller use) to the parameters this plant flies with. Default all
    /// 1; not serialised then, so configs without it read and write the same.
    #[serde(skip_serializing_if = "Mismatch::is_nominal")]
    pub mismatch: Mismatch,
}

impl PlantConfig {
    /// Validate every nested section; the field path is prefixed with the
    /// section (`params.mass_kg`, `integrator.rtol`, `noise.pos_std_m`, `initial_state[3]`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.params.validate().map_err(|e| e.within("params"))?;
        self.integrator
            .validate()
            .map_err(|e| e.within("integrator"))?;
        self.noise.validate().map_err(|e| e.within("noise"))?;
        self.mismatch.validate().map_err(|e| e.within("mismatch"))?;
        self.mismatch
            .apply(&self.params)
            .validate()
            .map_err(|e| e.within("mismatch"))?;
        validate::all_finite("initial_state", &self.initial_state)?;
        Ok(())
    }
}

/// Divergence bounds checked after every tick.
/// Angles \[rad\]: far beyond any flight, but wrapping yaw may legitimately grow.
pub const MAX_ABS_ANGLE_RAD: f64 = 100.0;
/// Angular rates \[rad/s\].
pub const MAX_ABS_RATE_RADPS: f64 = 1e4;
/// Positions \[m\].
pub const MAX_ABS_POS_M: f64 = 1e5;
/// Velocities \[m/s\].
pub const MAX_ABS_VEL_MPS: f64 = 1e4;

/// Why a tick failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantError {
    /// A state component became non-finite or left its bound during the tick
    /// ending at `t_s` \[s\]. `what` is the component name (`"phi"`, `"zdot"`, ...).
    Diverged {
        /// End of the tick \[s\].
        t_s: f64,
        /// The state component's name.
        what: &'static str,
        /// Its value (non-finite or out of bounds; the unit is the component's).
        value: f64,
    },
    /// The integrator failed during the tick ending at `t_s` \[s\].
    Integrator {
        /// End of the tick \[s\].
        t_s: f64,
        /// What the integrator reported.
        source: IntegrateError,
    },
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Diverged { t_s, what, value } => {
                write!(
                    f,
                    "plant diverged in the tick ending at t = {t_s:.6} s: {what} = {value:e}"
                )
            }
            Self::Integrator { t_s, source } => {
                write!(
                    f,
                    "plant integration failed in the tick ending at t = {t_s:.6} s: {source}"
                )
            }
        }
    }
}

impl std::error::Error for PlantError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Integrator { source, .. } => Some(source),
            Self::Diverged { .. } => None,
        }
    }
}

/// What one tick used and cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// The disturbance held over the tick, `(phi, theta, psi, z, x, y)` (rad/s^2, m/s^2).
    pub disturbance: [f64; 6],
    /// The residual rotor speed `Omega` held over the tick \[rad/s\].
    pub omega: f64,
    /// Integrator substeps (RK4: one accepted).
    pub stats: StepStats,
}

/// Everything needed to resume a [`Plant`] built with the same config, seed
/// and `dt` bit for bit (e.g. in a restarted process).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantSnapshot {
    /// State in eq (3) order.
    pub state: [f64; 12],
    /// Simulated time \[s\] (`ticks * dt`).
    pub time_s: f64,
    /// Ticks advanced since the start.
    pub ticks: u64,
    /// RNG stream positions.
    pub noise: NoiseSnapshot,
}

/// The body of [`Plant::advance`], expanded once for the baseline CPU and
/// once in an AVX2 function: a macro, not a function, so that the
/// right-hand side's closure is defined inside each (a closure inherits its
/// function's target features).
macro_rules! advance_body {
    ($plant:ident, $u:ident) => {{
        let omega = mixing::residual_omega($u, &$plant.params);
        let d = $plant.noise.disturbance();
        let c = $plant.coeffs;
        // No cache of the first stage's sin and cos (the last stage of the
        // tick before computed them at the same angles): with the kernels
        // vectorised, computing them again costs less than keeping and
        // comparing a cache (callgrind). The same bits either way.
        let f = |x: &State| dynamics::derivative(x, &$u, omega, &d, &c);
        let t_end = ($plant.ticks + 1) as f64 * $plant.dt_s;
        let (x_new, stats) = match $plant.integrator.kind {
            IntegratorKind::Rk4 => (
                integrate::rk4_step(f, &$plant.x, $plant.dt_s),
                StepStats {
                    accepted: 1,
                    rejected: 0,
                },
            ),
            IntegratorKind::Dopri5 => {
                match integrate::dopri5_step(f, &$plant.x, $plant.dt_s, &$plant.integrator) {
                    Ok(r) => r,
                    Err(IntegrateError::NonFinite { .. }) => {
                        return Err(PlantError::Diverged {
                            t_s: t_end,
                            what: "state (non-finite during integration)",
                            value: f64::NAN,
                        })
                    }
                    Err(source) => return Err(PlantError::Integrator { t_s: t_end, source }),
                }
            }
        };
        check_bounds(&x_new, t_end)?;
        $plant.x = x_new;
        $plant.ticks += 1;
        Ok(StepInfo {
            disturbance: d,
            omega,
            stats,
        })
    }};
}

/// The simulated quadrotor, advanced one control tick at a time with
/// `u`, `Omega` and the disturbance held over the tick.
#[derive(Debug, Clone)]
pub struct Plant {
    params: QuadParams,
    coeffs: Coeffs,
    integrator: IntegratorConfig,
    noise: Noise,
    dt_s: f64,
    x: State,
    ticks: u64,
}

impl Plant {
    /// A plant at `cfg.initial_state`, time 0, with noise seeded by `seed`, advanced
    /// in ticks of `dt_s` \[s\], flying the true parameters
    /// `cfg.mismatch.apply(&cfg.params)`. Call `cfg.validate()` first; a
    /// non-positive `dt_s` makes every [`Plant::advance`] with Dormand-Prince fail.
    pub fn new(cfg: &PlantConfig, seed: u64, dt_s: f64) -> Plant {
        let params = cfg.mismatch.apply(&cfg.params);
        Plant {
            params,
            coeffs: params.coeffs(),
            integrator: cfg.integrator,
            noise: Noise::new(seed, &cfg.noise),
            dt_s,
            x: State::from_column_slice(&cfg.initial_state),
            ticks: 0,
        }
    }

    /// True state (eq 3 order; rad, rad/s, m, m/s).
    pub fn state(&self) -> State {
        self.x
    }

    /// Simulated time \[s\] = ticks advanced times `dt` (no accumulated rounding).
    pub fn time_s(&self) -> f64 {
        self.ticks as f64 * self.dt_s
    }

    /// Ticks advanced so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Tick length \[s\].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Noisy measurement of the current state (draws from the measurement stream).
    pub fn measure(&mut self) -> Measurement {
        self.noise.measure(&self.x)
    }

    /// Advance one tick with inputs `u = [u1, u2, u3, u4]` \[N\] held over it:
    /// `Omega` from the inverse rotor mixing of eq (2), this tick's disturbance
    /// from the disturbance stream, then the configured integrator over `dt`.
    ///
    /// On error the state and time are left at the start of the tick (the
    /// disturbance of the tick has been drawn). Divergence means any
    /// non-finite component, `|angle| > 100 rad`, `|rate| > 1e4 rad/s`,
    /// `|position| > 1e5 m` or `|velocity| > 1e4 m/s`.
    pub fn advance(&mut self, u: [f64; 4]) -> Result<StepInfo, PlantError> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `advance_avx2` only needs the CPU to have AVX and AVX2,
            // which it was just asked (the check is cached by std).
            return unsafe { self.advance_avx2(u) };
        }
        self.advance_impl(u)
    }

    /// [`Plant::advance`] compiled for AVX2 (the sweep's per-tick
    /// cost): the Dormand-Prince stages and the right-hand side in 256-bit
    /// registers. The same operations in the same order, and Rust never
    /// contracts `a * b + c` into an FMA (nor is FMA enabled), so the same
    /// bits as the baseline build: only the instructions differ.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2")]
    fn advance_avx2(&mut self, u: [f64; 4]) -> Result<StepInfo, PlantError> {
        advance_body!(self, u)
    }

    /// [`Plant::advance`] for any CPU.
    fn advance_impl(&mut self, u: [f64; 4]) -> Result<StepInfo, PlantError> {
        advance_body!(self, u)
    }

    /// State, time and RNG positions.
    pub fn snapshot(&self) -> PlantSnapshot {
        let mut state = [0.0; 12];
        state.copy_from_slice(self.x.as_slice());
        PlantSnapshot {
            state,
            time_s: self.time_s(),
            ticks: self.ticks,
            noise: self.noise.snapshot(),
        }
    }

    /// Resume from `s`; the plant must have been built with the same config,
    /// seed and `dt` as the one snapshot. Time is restored from `s.ticks`.
    pub fn restore(&mut self, s: &PlantSnapshot) {
        self.x = State::from_column_slice(&s.state);
        self.ticks = s.ticks;
        self.noise.restore(&s.noise);
    }
}

/// The bound of `|x_i|` of each state component (eq 3 order).
const LIMITS: [f64; 12] = {
    let mut l = [0.0; 12];
    let mut i = 0;
    while i < 12 {
        l[i] = match i {
            PHI | THETA | PSI => MAX_ABS_ANGLE_RAD,
            PHIDOT | THETADOT | PSIDOT => MAX_ABS_RATE_RADPS,
            Z | X | Y => MAX_ABS_POS_M,
            _ => MAX_ABS_VEL_MPS,
        };
        i += 1;
    }
    l
};

/// `true` when every component of `x` is within its bound (a NaN is not):
/// one comparison a component and no branch, so that the tick's check is a
/// few vector instructions; [`check_bounds`] names the culprit.
#[inline(always)]
fn within_bounds(x: &State) -> bool {
    let mut ok = true;
    for (v, limit) in x.iter().zip(LIMITS) {
        ok &= v.abs() <= limit;
    }
    ok
}

/// First component of `x` that is non-finite or out of bounds.
#[inline(always)]
fn check_bounds(x: &State, t_s: f64) -> Result<(), PlantError> {
    if within_bounds(x) {
        return Ok(());
    }
    out_of_bounds(x, t_s)
}

/// [`check_bounds`] of a state that is not [`within_bounds`].
#[cold]
#[inline(never)]
fn out_of_bounds(x: &State, t_s: f64) -> Result<(), PlantError> {
    for (i, limit) in LIMITS.into_iter().enumerate() {
        let v = x[i];
        if !v.is_finite() || v.abs() > limit {
            return Err(PlantError::Diverged {
                t_s,
                what: STATE_NAMES[i],
                value: v,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
