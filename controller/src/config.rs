//! Controller configuration (docs/decisions.md G1, C4, B1, B2).

use quad_common::validate::{non_negative, positive};
use quad_common::ConfigError;
use serde::{Deserialize, Serialize};

use crate::law::{ChannelGains, Surface};

/// Which controller runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Nonlinear-surface SMC (eq 11-20 with docs/decisions.md S1, S2, C1-C4).
    #[default]
    Nsmc,
    /// Conventional SMC: the same law with `q = 0` on every channel (linear
    /// surface eq 9), always on the eq (11) form.
    Smc,
    /// PX4-style cascade (docs/decisions.md B2).
    Pid,
}

/// Sliding-mode controller configuration (NSMC; the SMC reuses it with `q = 0`).
///
/// Deserialisation refuses unknown fields and fills every missing field from
/// [`SmcConfig::default`], *per channel*: a `[nsmc.x]` table that only sets
/// `q` keeps the x defaults for the other gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "SmcConfigDe")]
pub struct SmcConfig {
    /// Gains of the roll channel `phi` (eq 9-19).
    pub phi: ChannelGains,
    /// Gains of the pitch channel `theta`.
    pub theta: ChannelGains,
    /// Gains of the yaw channel `psi`.
    pub psi: ChannelGains,
    /// Gains of the height channel `z`.
    pub z: ChannelGains,
    /// Gains of the horizontal channel `x` (eq 20's virtual input).
    pub x: ChannelGains,
    /// Gains of the horizontal channel `y` (eq 20's virtual input).
    pub y: ChannelGains,
    /// Sliding surface of the NSMC (default eq 11, docs/decisions.md S1).
    pub surface: Surface,
    /// Limit on the tilt commands `phi_d, theta_d` \[deg\] (C4: 30).
    pub tilt_limit_deg: f64,
    /// `u4` is clipped to `[0, u4_max_factor m g]` \[1\] (C4: 3).
    pub u4_max_factor: f64,
}

impl Default for SmcConfig {
    fn default() -> Self {
        Self {
            phi: ChannelGains::attitude_default(),
            theta: ChannelGains::attitude_default(),
            psi: ChannelGains::attitude_default(),
            z: ChannelGains::attitude_default(),
            x: ChannelGains::x_default(),
            y: ChannelGains::y_default(),
            surface: Surface::Eq11,
            tilt_limit_deg: 30.0,
            u4_max_factor: 3.0,
        }
    }
}

impl SmcConfig {
    /// The channels in the order `(phi, theta, psi, z, x, y)` of `Command::sliding`.
    pub fn channels(&self) -> [ChannelGains; 6] {
        [self.phi, self.theta, self.psi, self.z, self.x, self.y]
    }

    /// Validate, naming the field (e.g. `theta.q` for an unstable surface, S2).
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, g) in quad_common::CHANNELS.iter().zip(self.channels()) {
            g.validate().map_err(|e| e.within(name))?;
        }
        validate_limits(self.tilt_limit_deg, self.u4_max_factor)
    }
}

fn validate_limits(tilt_limit_deg: f64, u4_max_factor: f64) -> Result<(), ConfigError> {
    positive("tilt_limit_deg", tilt_limit_deg)?;
    if tilt_limit_deg >= 90.0 {
        return Err(ConfigError::new(
            "tilt_limit_deg",
            format!("must be < 90, got {tilt_limit_deg}"),
        ));
    }
    positive("u4_max_factor", u4_max_factor)
}

/// Partial channel gains: what a TOML table may set.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ChannelPatch {
    lambda: Option<f64>,
    mu_a: Option<f64>,
    mu_b: Option<f64>,
    beta: Option<f64>,
    q: Option<f64>,
    a: Option<f64>,
}

impl ChannelPatch {
    fn over(self, b: ChannelGains) -> ChannelGains {
        ChannelGains {
            lambda: self.lambda.unwrap_or(b.lambda),
            mu_a: self.mu_a.unwrap_or(b.mu_a),
            mu_b: self.mu_b.unwrap_or(b.mu_b),
            beta: self.beta.unwrap_or(b.beta),
            q: self.q.unwrap_or(b.q),
            a: self.a.unwrap_or(b.a),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct SmcConfigDe {
    phi: ChannelPatch,
    theta: ChannelPatch,
    psi: ChannelPatch,
    z: ChannelPatch,
    x: ChannelPatch,
    y: ChannelPatch,
    surface: Option<Surface>,
    tilt_limit_deg: Option<f64>,
    u4_max_factor: Option<f64>,
}

impl From<SmcConfigDe> for SmcConfig {
    fn from(d: SmcConfigDe) -> Self {
        let b = SmcConfig::default();
        SmcConfig {
            phi: d.phi.over(b.phi),
            theta: d.theta.over(b.theta),
            psi: d.psi.over(b.psi),
            z: d.z.over(b.z),
            x: d.x.over(b.x),
            y: d.y.over(b.y),
            surface: d.surface.unwrap_or(b.surface),
            tilt_limit_deg: d.tilt_limit_deg.unwrap_or(b.tilt_limit_deg),
            u4_max_factor: d.u4_max_factor.unwrap_or(b.u4_max_factor),
        }
    }
}

/// PX4-style cascade (docs/decisions.md B2). Translational arrays are `(x, y, z)`,
/// rotational arrays `(phi, theta, psi)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidConfig {
    /// Position P \[1/s\]: velocity setpoint per metre of error. Default 0.95/0.95/1.0.
    pub pos_p: [f64; 3],
    /// Velocity P \[1/s\]: acceleration per m/s of error. Default 1.8/1.8/4.0.
    pub vel_p: [f64; 3],
    /// Velocity I \[1/s^2\]. Default 0.4/0.4/2.0.
    pub vel_i: [f64; 3],
    /// Attitude P \[1/s\]: rate setpoint per rad of error. Default 6.5/6.5/2.8.
    pub att_p: [f64; 3],
    /// Rate P \[1/s\]: angular acceleration per rad/s of error. Default 20/20/10.
    pub rate_p: [f64; 3],
    /// Rate I \[1/s^2\]. Default 40/40/10.
    pub rate_i: [f64; 3],
    /// Optional anti-windup clamp on the velocity integral's contribution
    /// `|vel_i * integral|` \[m/s^2\]. Default none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vel_i_limit_mps2: Option<[f64; 3]>,
    /// Optional anti-windup clamp on the rate integral's contribution
    /// `|rate_i * integral|` \[rad/s^2\]. Default none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_i_limit_radps2: Option<[f64; 3]>,
    /// Limit on the tilt commands \[deg\]. Default 30 (as C4).
    pub tilt_limit_deg: f64,
    /// `u4` is clipped to `[0, u4_max_factor m g]`. Default 3 (as C4).
    pub u4_max_factor: f64,
}

impl Default for PidConfig {
    fn default() -> Self {
        Self {
            pos_p: [0.95, 0.95, 1.0],
            vel_p: [1.8, 1.8, 4.0],
            vel_i: [0.4, 0.4, 2.0],
            att_p: [6.5, 6.5, 2.8],
            rate_p: [20.0, 20.0, 10.0],
            rate_i: [40.0, 40.0, 10.0],
            vel_i_limit_mps2: None,
            rate_i_limit_radps2: None,
            tilt_limit_deg: 30.0,
            u4_max_factor: 3.0,
        }
    }
}

impl PidConfig {
    /// Validate, naming the field (e.g. `rate_i[2]`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let arrays: [(&str, &[f64; 3]); 6] = [
            ("pos_p", &self.pos_p),
            ("vel_p", &self.vel_p),
            ("vel_i", &self.vel_i),
            ("att_p", &self.att_p),
            ("rate_p", &self.rate_p),
            ("rate_i", &self.rate_i),
        ];
        for (name, v) in arrays {
            for (i, x) in v.iter().enumerate() {
                non_negative(&format!("{name}[{i}]"), *x)?;
            }
        }
        for (name, v) in [
            ("vel_i_limit_mps2", &self.vel_i_limit_mps2),
            ("rate_i_limit_radps2", &self.rate_i_limit_radps2),
        ] {
            if let Some(v) = v {
                for (i, x) in v.iter().enumerate() {
                    non_negative(&format!("{name}[{i}]"), *x)?;
                }
            }
        }
        validate_limits(self.tilt_limit_deg, self.u4_max_factor)
    }
}

/// All controller configuration (the kind is chosen separately).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// NSMC gains (the conventional SMC uses them with `q = 0`).
    pub nsmc: SmcConfig,
    /// PX4-style cascade.
    pub pid: PidConfig,
    /// Close the horizontal position loop (eq 19, 20). `false` holds level
    /// attitude, `phi_d = theta_d = 0`, with only altitude and attitude
    /// closed: scenario A (paper Fig 5, attitude stabilisation).
    pub horizontal_loop: bool,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            nsmc: SmcConfig::default(),
            pid: PidConfig::default(),
            horizontal_loop: true,
        }
    }
}

impl ControllerConfig {
    /// Validate, naming the field by its dotted path (e.g. `nsmc.phi.q`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.nsmc.validate().map_err(|e| e.within("nsmc"))?;
        self.pid.validate().map_err(|e| e.within("pid"))
    }
}
