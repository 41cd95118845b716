//! Controllers of the quadrotor pipeline and the reference trajectories.
//!
//! * [`ControllerKind::Nsmc`]: nonlinear-surface sliding mode control, paper
//!   eq (9)-(20) as corrected by docs/decisions.md S1, S2, C1-C4, G1.
//! * [`ControllerKind::Smc`]: conventional SMC, the same law with `q = 0` on
//!   every channel (bit-identical to NSMC configured with all `q = 0`).
//! * [`ControllerKind::Pid`]: the PX4-style cascade of docs/decisions.md B2.
//! * [`reference`](mod@reference): hold, minimum-jerk and step position references.
//!
//! [`Controller::step`] is pure and allocation-free; it never panics.

#![warn(missing_docs)]

pub mod config;
pub mod job;
pub mod law;
/// The references live in `quad-common` (shared with `quad_wire::controller`).
pub use quad_common::reference;

pub use config::{ControllerConfig, ControllerKind, PidConfig, SmcConfig};
pub use law::{desired_angles, sat, sliding_law, sliding_law_with, wrap_pi, ChannelGains, Surface};
pub use reference::Trajectory;

use law::clip;
use quad_common::mixing::residual_omega;
use quad_common::{Coeffs, Command, Estimate, QuadParams, Reference};
use serde::{Deserialize, Serialize};

/// Below this total thrust \[N\] the horizontal thrust direction is undefined
/// and `ux = uy = 0` is used.
const U4_EPS_N: f64 = 1e-6;
/// Floor of `cos phi cos theta` in the thrust law (C4).
const MIN_TILT_COS: f64 = 0.3;

/// The whole internal state of a [`Controller`]: restoring it into a
/// controller built with the same kind, config, params and `dt` resumes the
/// command sequence bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ControllerState {
    /// The previous tick's command `u` \[N\] (zero before the first tick).
    pub prev_u: [f64; 4],
    /// `Omega` \[rad/s\] of `prev_u` (eq 2), used by the attitude law (C4).
    pub prev_omega: f64,
    /// PID velocity-error integrals `(x, y, z)` \[m\].
    pub vel_int: [f64; 3],
    /// PID rate-error integrals `(phi, theta, psi)` \[rad\].
    pub rate_int: [f64; 3],
}

/// A controller with its state. `Clone`, allocation-free.
#[derive(Debug, Clone)]
pub struct Controller {
    kind: ControllerKind,
    params: QuadParams,
    coeffs: Coeffs,
    /// `(phi, theta, psi, z, x, y)`, with `q = 0` already applied for SMC.
    gains: [ChannelGains; 6],
    /// `(sin theta_s, cos theta_s)` of each channel's `gains` (eq 11, 12).
    trig: [(f64, f64); 6],
    surface: Surface,
    pid: PidConfig,
    sin_tilt: f64,
    u4_max_n: f64,
    /// Close the horizontal loop (`ControllerConfig::horizontal_loop`).
    horizontal_loop: bool,
    dt_s: f64,
    state: ControllerState,
}

impl Controller {
    /// Build a controller of `kind` for the control period `dt_s` \[s\]. The
    /// config is expected to be validated ([`ControllerConfig::validate`]); an
    /// invalid one does not make `step` panic. For [`ControllerKind::Smc`]
    /// every `q` is set to 0 and the surface to eq (11) (docs/decisions.md B1).
    pub fn new(
        kind: ControllerKind,
        cfg: &ControllerConfig,
        params: &QuadParams,
        dt_s: f64,
    ) -> Self {
        let mut gains = cfg.nsmc.channels();
        let mut surface = cfg.nsmc.surface;
        if kind == ControllerKind::Smc {
            for g in &mut gains {
                g.q = 0.0;
            }
            // The conventional SMC slides on the linear surface of eq (9).
            surface = Surface::Eq11;
        }
        let (tilt_deg, u4_factor) = match kind {
            ControllerKind::Pid => (cfg.pid.tilt_limit_deg, cfg.pid.u4_max_factor),
            _ => (cfg.nsmc.tilt_limit_deg, cfg.nsmc.u4_max_factor),
        };
        Self {
            kind,
            params: *params,
            coeffs: params.coeffs(),
            gains,
            trig: gains.map(|g| g.theta_s_sin_cos()),
            surface,
            pid: cfg.pid,
            sin_tilt: tilt_deg.to_radians().sin(),
            u4_max_n: u4_factor * params.mass_kg * params.gravity_mps2,
            horizontal_loop: cfg.horizontal_loop,
            dt_s,
            state: ControllerState::default(),
        }
    }

    /// The kind this controller was built with.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// Copy of the internal state.
    pub fn snapshot(&self) -> ControllerState {
        self.state
    }

    /// Replace the internal state (e.g. in a restarted process).
    pub fn restore(&mut self, state: ControllerState) {
        self.state = state;
    }

    /// One control tick from the estimate `est` and the reference `r`; keeps
    /// the command and its `Omega` (eq 2) for the next tick's law
    /// (docs/decisions.md C4).
    pub fn step(&mut self, est: &Estimate, r: &Reference) -> Command {
        let cmd = match self.kind {
            ControllerKind::Nsmc | ControllerKind::Smc => self.step_smc(est, r),
            ControllerKind::Pid => self.step_pid(est, r),
        };
        self.state.prev_u = cmd.u;
        self.state.prev_omega = residual_omega(cmd.u, &self.params);
        cmd
    }

    /// Total thrust \[N\] for a desired vertical acceleration `acc_z` \[m/s^2\]:
    /// `u4 = m (g + acc_z)/max(cos phi cos theta, 0.3)` clipped to `[0, u4_max]`
    /// (eq 18; docs/decisions.md C3, C4).
    #[inline]
    fn thrust(&self, acc_z: f64, angles: &[f64; 3]) -> f64 {
        let c = &self.coeffs;
        let tilt = (angles[0].cos() * angles[1].cos()).max(MIN_TILT_COS);
        clip(c.m * (c.g + acc_z) / tilt, 0.0, self.u4_max_n)
    }

    /// Desired `(phi_d, theta_d)` \[rad\] from desired horizontal accelerations
    /// \[m/s^2\]: `ux = m acc_x/u4`, `uy = m acc_y/u4` (eq 19, C3), then eq (20)
    /// (docs/decisions.md C4); `(0, 0)` with the horizontal loop open (SC-A).
    #[inline]
    fn tilt_commands(&self, acc_x: f64, acc_y: f64, u4: f64, psi: f64) -> [f64; 2] {
        if !self.horizontal_loop {
            return [0.0, 0.0];
        }
        let (ux, uy) = if u4 > U4_EPS_N {
            (self.coeffs.m * acc_x / u4, self.coeffs.m * acc_y / u4)
        } else {
            (0.0, 0.0)
        };
        desired_angles(ux, uy, psi, self.sin_tilt)
    }

    /// NSMC / SMC tick (eq 15, 17-20; docs/decisions.md §4, C3, C4, B1):
    /// altitude, then position and eq (20), then attitude with the
    /// observer's corrections.
    ///
    /// * z: `e1 = z - z_ref`, `e2 = zdot - zref'`, `v1 = e2`,
    ///   `u4 = m (g + z_ref'' + e2'_cmd)/max(cos phi cos theta, 0.3)` in `[0, 3 m g]`.
    /// * x, y: `ux = m (x_ref'' + e2'_cmd)/u4`, `uy` likewise; eq (20) with
    ///   tilt clipping; `psi_d = 0`, `phi_d' = phi_d'' = 0`.
    /// * attitude: `e1 = angle_hat - angle_d` (yaw wrapped to `[-pi, pi)`),
    ///   `e2 = rate_hat`, `v1 = angle_dot`;
    ///   `u1 = (e2'_cmd - c1 x4h x6h - s_r c2 x4h Omega - accel_corr1)/c6`,
    ///   `u2 = (e2'_cmd - c3 x2h x6h - s_p c4 x2h Omega - accel_corr2)/c7`,
    ///   `u3 = (e2'_cmd - c5 x2h x4h - accel_corr3)/c8`, `Omega` of the previous tick's `u`.
    fn step_smc(&mut self, est: &Estimate, r: &Reference) -> Command {
        let g = &self.gains;
        let tr = self.trig;
        let s = self.surface;
        let mut sliding = [0.0; 6];

        // Altitude (channel 3).
        let ez1 = est.pos[2] - r.pos[2];
        let ez2 = est.vel[2] - r.vel[2];
        let (az, sz) = sliding_law_with(&g[3], tr[3], s, ez1, ez2, ez2);
        sliding[3] = sz;
        let u4 = self.thrust(r.acc[2] + az, &est.angles);

        // Position (channels 4, 5).
        let ex2 = est.vel[0] - r.vel[0];
        let (ax, sx) = sliding_law_with(&g[4], tr[4], s, est.pos[0] - r.pos[0], ex2, ex2);
        let ey2 = est.vel[1] - r.vel[1];
        let (ay, sy) = sliding_law_with(&g[5], tr[5], s, est.pos[1] - r.pos[1], ey2, ey2);
        sliding[4] = sx;
        sliding[5] = sy;
        let [phi_d, theta_d] = self.tilt_commands(r.acc[0] + ax, r.acc[1] + ay, u4, est.angles[2]);
        let angle_ref = [phi_d, theta_d, 0.0];

        // Attitude (channels 0..2).
        let mut acc = [0.0; 3];
        for j in 0..3 {
            let mut e1 = est.angles[j] - angle_ref[j];
            if j == 2 {
                e1 = wrap_pi(e1);
            }
            let (a, sj) = sliding_law_with(&g[j], tr[j], s, e1, est.rates[j], est.angle_dot[j]);
            acc[j] = a;
            sliding[j] = sj;
        }
        let c = &self.coeffs;
        let omega = self.state.prev_omega;
        let [x2, x4, x6] = est.rates;
        let u1 = (acc[0] - c.c1 * x4 * x6 - c.s_r * c.c2 * x4 * omega - est.accel_corr[0]) / c.c6;
        let u2 = (acc[1] - c.c3 * x2 * x6 - c.s_p * c.c4 * x2 * omega - est.accel_corr[1]) / c.c7;
        let u3 = (acc[2] - c.c5 * x2 * x4 - est.accel_corr[2]) / c.c8;
        Command {
            u: [u1, u2, u3, u4],
            sliding,
            angle_ref,
        }
    }

    /// PX4-style cascade (docs/decisions.md B2): position P -> velocity PI (+ reference
    /// velocity and acceleration feed-forward) -> acceleration -> thrust and
    /// tilt via the same eq (20) mapping; attitude P -> rate setpoint; rate PI
    /// on `est.rates` -> angular acceleration -> `u1..u3` dividing by `c6, c7, c8`.
    /// Integrators: forward accumulation `I += e dt`, optionally clamped.
    fn step_pid(&mut self, est: &Estimate, r: &Reference) -> Command {
        let p = &self.pid;
        let dt = self.dt_s;
        let st = &mut self.state;
        let mut acc_sp = [0.0; 3];
        for i in 0..3 {
            let vel_sp = p.pos_p[i] * (r.pos[i] - est.pos[i]) + r.vel[i];
            let ev = vel_sp - est.vel[i];
            st.vel_int[i] += ev * dt;
            if let Some(lim) = p.vel_i_limit_mps2 {
                st.vel_int[i] = clamp_integral(st.vel_int[i], p.vel_i[i], lim[i]);
            }
            acc_sp[i] = p.vel_p[i] * ev + p.vel_i[i] * st.vel_int[i] + r.acc[i];
        }
        let u4 = self.thrust(acc_sp[2], &est.angles);
        let [phi_d, theta_d] = self.tilt_commands(acc_sp[0], acc_sp[1], u4, est.angles[2]);
        let st = &mut self.state;
        let angle_ref = [phi_d, theta_d, 0.0];
        let mut alpha = [0.0; 3];
        for j in 0..3 {
            let mut e = angle_ref[j] - est.angles[j];
            if j == 2 {
                e = wrap_pi(e);
            }
            let rate_sp = p.att_p[j] * e;
            let er = rate_sp - est.rates[j];
            st.rate_int[j] += er * dt;
            if let Some(lim) = p.rate_i_limit_radps2 {
                st.rate_int[j] = clamp_integral(st.rate_int[j], p.rate_i[j], lim[j]);
            }
            alpha[j] = p.rate_p[j] * er + p.rate_i[j] * st.rate_int[j];
        }
        let c = &self.coeffs;
        Command {
            u: [alpha[0] / c.c6, alpha[1] / c.c7, alpha[2] / c.c8, u4],
            sliding: [0.0; 6],
            angle_ref,
        }
    }
}

/// Clamp an integral so that `|gain * integral| <= limit`.
#[inline]
fn clamp_integral(integral: f64, gain: f64, limit: f64) -> f64 {
    if gain > 0.0 {
        let m = limit / gain;
        clip(integral, -m, m)
    } else {
        integral
    }
}

#[cfg(test)]
mod tests;
