//! Shared vocabulary of the quadrotor pipeline.
//!
//! * [`params`]: the physical model of paper Table 1 with docs/decisions.md P1-P5,
//!   and the coefficients `c1..c8` of eq (4).
//! * [`mixing`]: rotor mixing of eq (2) and its inverse.
//! * [`types`]: the in-process values passed between stages (measurement,
//!   estimate, command, reference). Plain `Copy` data, no allocation.
//! * [`reference`](mod@reference): the position references (hold, minimum-jerk, step), [`Trajectory::eval`].
//! * [`scenario`]: the scenario catalog of docs/decisions.md SC-A..SC-C as plain data.
//! * [`validate`]: the one error type for config validation, naming the field.
//!
//! No transport here: the shared-memory samples, service names, protocol
//! version and the stage shell live in the `quad-wire` crate, so that the
//! stage libraries (and a pure simulation) compile without iceoryx2.

#![warn(missing_docs)]

pub mod mixing;
pub mod params;
pub mod reference;
pub mod scenario;
pub mod types;
pub mod validate;
pub mod wait;

pub use params::{Coeffs, QuadParams};
pub use reference::Trajectory;
pub use types::*;
pub use validate::ConfigError;

/// Plant state of eq (3): `[phi, phidot, theta, thetadot, psi, psidot, z, zdot, X, Xdot, Y, Ydot]`,
/// angles in rad, rates in rad/s, positions in m, velocities in m/s.
pub type State = nalgebra::SVector<f64, 12>;

/// Indices into [`State`] (eq 3, zero based: `x1` is `PHI`).
pub mod idx {
    /// Roll angle `phi` \[rad\] (`x1`).
    pub const PHI: usize = 0;
    /// Roll rate `phidot` \[rad/s\] (`x2`).
    pub const PHIDOT: usize = 1;
    /// Pitch angle `theta` \[rad\] (`x3`).
    pub const THETA: usize = 2;
    /// Pitch rate `thetadot` \[rad/s\] (`x4`).
    pub const THETADOT: usize = 3;
    /// Yaw angle `psi` \[rad\] (`x5`).
    pub const PSI: usize = 4;
    /// Yaw rate `psidot` \[rad/s\] (`x6`).
    pub const PSIDOT: usize = 5;
    /// Height `z` \[m\] (`x7`).
    pub const Z: usize = 6;
    /// Vertical velocity `zdot` \[m/s\] (`x8`).
    pub const ZDOT: usize = 7;
    /// Position `X` \[m\] (`x9`).
    pub const X: usize = 8;
    /// Velocity `Xdot` \[m/s\] (`x10`).
    pub const XDOT: usize = 9;
    /// Position `Y` \[m\] (`x11`).
    pub const Y: usize = 10;
    /// Velocity `Ydot` \[m/s\] (`x12`).
    pub const YDOT: usize = 11;
}

/// Names of the twelve state components, in [`State`] order (CSV column names).
pub const STATE_NAMES: [&str; 12] = [
    "phi", "phidot", "theta", "thetadot", "psi", "psidot", "z", "zdot", "x", "xdot", "y", "ydot",
];

/// Channel names in the order used for sliding variables and metrics.
pub const CHANNELS: [&str; 6] = ["phi", "theta", "psi", "z", "x", "y"];

/// Time of tick `k` \[s\]: `k dt`, computed, never accumulated, so that every
/// process of a run agrees on it bit for bit.
#[inline]
pub fn tick_time(k: u64, dt_s: f64) -> f64 {
    k as f64 * dt_s
}

/// Length of the estimator's resume snapshot \[f64 words\] (`EstimateMsg::state`
/// on the wire; `quad_estimator::job::state_to_wire`). Here, not in `quad-wire`,
/// because the estimator library packs it without depending on the transport.
pub const ESTIMATOR_STATE_LEN: usize = 19;
/// Length of the controller's resume snapshot \[f64 words\] (`CommandMsg::state`
/// on the wire; `quad_controller::job::state_to_wire`).
pub const CONTROLLER_STATE_LEN: usize = 11;
