//! Position references (docs/decisions.md SC-A..SC-C): hold, minimum-jerk
//! through waypoints, and a set-point step. [`Trajectory::eval`] is pure and
//! allocation-free. Here, beside the [`Reference`] it yields, so that every
//! controller (the built-in laws, `quad_wire::controller` for a user's
//! law) evaluates the reference of a tick the same way.

use crate::scenario::ReferenceSpec;
use crate::validate::{finite, positive};
use crate::{ConfigError, Reference};
use serde::{Deserialize, Serialize};

/// A position reference in `(x, y, z)` \[m\].
///
/// TOML form (internally tagged by `kind`):
/// `kind = "hold"`, `pos = [..]`;
/// `kind = "min_jerk"`, `waypoints = [[..], ..]`, `start_s`, `segment_s`;
/// `kind = "step"`, `from`, `to`, `at_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Trajectory {
    /// Constant position.
    Hold {
        /// The position held `(x, y, z)` \[m\].
        pos: [f64; 3],
    },
    /// Minimum-jerk segments `s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5` of
    /// `segment_s` \[s\] each between consecutive waypoints \[m\], starting at
    /// `start_s` \[s\]; at rest at every waypoint; holds the first point before
    /// the start and the last point after the end.
    MinJerk {
        /// The points passed through, in order, `(x, y, z)` \[m\].
        waypoints: Vec<[f64; 3]>,
        /// When the first segment starts \[s\].
        start_s: f64,
        /// Duration of each segment \[s\].
        segment_s: f64,
    },
    /// Holds `from` \[m\] before `at_s` \[s\] and `to` \[m\] from `at_s` on.
    Step {
        /// The position before the step `(x, y, z)` \[m\].
        from: [f64; 3],
        /// The position from the step on `(x, y, z)` \[m\].
        to: [f64; 3],
        /// When the step happens \[s\].
        at_s: f64,
    },
}

impl Default for Trajectory {
    fn default() -> Self {
        Trajectory::Hold { pos: [0.0; 3] }
    }
}

fn rest(pos: [f64; 3]) -> Reference {
    Reference {
        pos,
        vel: [0.0; 3],
        acc: [0.0; 3],
    }
}

fn finite3(field: &str, v: &[f64; 3]) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        finite(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

impl From<ReferenceSpec> for Trajectory {
    /// The reference of a catalog scenario (docs/decisions.md SC-A..SC-C).
    fn from(r: ReferenceSpec) -> Self {
        match r {
            ReferenceSpec::Hold { pos_m } => Trajectory::Hold { pos: pos_m },
            ReferenceSpec::MinJerk {
                waypoints_m,
                start_s,
                segment_s,
            } => Trajectory::MinJerk {
                waypoints: waypoints_m.to_vec(),
                start_s,
                segment_s,
            },
            ReferenceSpec::Step { from_m, to_m, at_s } => Trajectory::Step {
                from: from_m,
                to: to_m,
                at_s,
            },
        }
    }
}

impl Trajectory {
    /// Refuse non-finite values, `segment_s <= 0` and empty waypoint lists,
    /// naming the field (e.g. `waypoints[2][1]`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            Trajectory::Hold { pos } => finite3("pos", pos),
            Trajectory::MinJerk {
                waypoints,
                start_s,
                segment_s,
            } => {
                if waypoints.is_empty() {
                    return Err(ConfigError::new(
                        "waypoints",
                        "must hold at least one waypoint",
                    ));
                }
                for (k, w) in waypoints.iter().enumerate() {
                    finite3(&format!("waypoints[{k}]"), w)?;
                }
                finite("start_s", *start_s)?;
                positive("segment_s", *segment_s)
            }
            Trajectory::Step { from, to, at_s } => {
                finite3("from", from)?;
                finite3("to", to)?;
                finite("at_s", *at_s)
            }
        }
    }

    /// Time \[s\] at which the reference comes to its final rest.
    pub fn end_s(&self) -> f64 {
        match self {
            Trajectory::Hold { .. } => 0.0,
            Trajectory::MinJerk {
                waypoints,
                start_s,
                segment_s,
            } => start_s + segment_s * waypoints.len().saturating_sub(1) as f64,
            Trajectory::Step { at_s, .. } => *at_s,
        }
    }

    /// Reference position \[m\], velocity \[m/s\] and acceleration \[m/s^2\] at `t_s` \[s\]
    /// (the `x_d`, `x_d'`, `x_d''` of eq 18, 19; docs/decisions.md SC-A..SC-C).
    pub fn eval(&self, t_s: f64) -> Reference {
        match self {
            Trajectory::Hold { pos } => rest(*pos),
            Trajectory::Step { from, to, at_s } => rest(if t_s < *at_s { *from } else { *to }),
            Trajectory::MinJerk {
                waypoints,
                start_s,
                segment_s,
            } => {
                let (Some(first), Some(last)) = (waypoints.first(), waypoints.last()) else {
                    return Reference::default();
                };
                let seg = *segment_s;
                let n_seg = waypoints.len() - 1;
                let tau = t_s - start_s;
                // Negated comparisons on purpose: NaN times hold the first point.
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                let before_or_degenerate = !(tau > 0.0) || !(seg > 0.0) || n_seg == 0;
                if before_or_degenerate {
                    return rest(if tau >= 0.0 && n_seg == 0 {
                        *last
                    } else {
                        *first
                    });
                }
                let kf = (tau / seg).floor();
                if kf >= n_seg as f64 {
                    return rest(*last);
                }
                let k = kf as usize;
                let (a, b) = (waypoints[k], waypoints[k + 1]);
                let s = tau / seg - kf;
                let (s2, s3) = (s * s, s * s * s);
                let pos_f = s3 * (10.0 - 15.0 * s + 6.0 * s2);
                let vel_f = s2 * (30.0 - 60.0 * s + 30.0 * s2) / seg;
                let acc_f = s * (60.0 - 180.0 * s + 120.0 * s2) / (seg * seg);
                let mut r = Reference::default();
                for i in 0..3 {
                    let d = b[i] - a[i];
                    r.pos[i] = a[i] + d * pos_f;
                    r.vel[i] = d * vel_f;
                    r.acc[i] = d * acc_f;
                }
                r
            }
        }
    }
}
