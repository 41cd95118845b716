//! The scenario catalog of docs/decisions.md SC-A..SC-C as plain data: initial
//! state, position reference, duration and which loops are closed. No
//! dependency on the stage crates: the orchestrator turns a [`ScenarioSpec`]
//! into its flight config (`FlightConfig::for_scenario`), the controller's
//! reference type is built from [`ReferenceSpec`], and the controller bench
//! flies the same data.

use serde::{Deserialize, Serialize};

use crate::idx;

/// The built-in scenarios of docs/decisions.md SC-A..SC-C.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Scenario {
    /// Paper Fig 5: 17 deg roll and pitch; hold level attitude and z = 0 (horizontal loop open); 5 s.
    A,
    /// Paper Figs 6-8: minimum-jerk tour (3,3,0) -> (7,7,5) in 8 s segments from t = 1 s; 60 s.
    B,
    /// Not in the paper: set-point step from (3,3,0) to (7,7,5) at t = 0; 30 s.
    C,
}

impl Scenario {
    /// Every scenario, in catalog order.
    pub const ALL: [Scenario; 3] = [Scenario::A, Scenario::B, Scenario::C];

    /// The scenario's one-letter name, as written in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::A => "A",
            Scenario::B => "B",
            Scenario::C => "C",
        }
    }

    /// The scenario's data (docs/decisions.md SC-A..SC-C).
    pub fn spec(self) -> ScenarioSpec {
        match self {
            Scenario::A => ScenarioSpec {
                scenario: self,
                initial_state: A_INITIAL_STATE,
                reference: ReferenceSpec::Hold {
                    pos_m: [0.0, 0.0, 0.0],
                },
                duration_s: 5.0,
                // Attitude stabilisation (Fig 5): level attitude, no horizontal loop.
                horizontal_loop: false,
            },
            Scenario::B => ScenarioSpec {
                scenario: self,
                initial_state: BC_INITIAL_STATE,
                reference: ReferenceSpec::MinJerk {
                    waypoints_m: &B_WAYPOINTS_M,
                    start_s: 1.0,
                    segment_s: 8.0,
                },
                duration_s: 60.0,
                horizontal_loop: true,
            },
            Scenario::C => ScenarioSpec {
                scenario: self,
                initial_state: BC_INITIAL_STATE,
                reference: ReferenceSpec::Step {
                    from_m: [3.0, 3.0, 0.0],
                    to_m: [7.0, 7.0, 5.0],
                    at_s: 0.0,
                },
                duration_s: 30.0,
                horizontal_loop: true,
            },
        }
    }
}

impl std::str::FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "A" | "a" => Ok(Scenario::A),
            "B" | "b" => Ok(Scenario::B),
            "C" | "c" => Ok(Scenario::C),
            other => Err(format!("unknown scenario `{other}` (expected A, B or C)")),
        }
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One degree \[rad\], as `PI / 180`.
const DEG: f64 = std::f64::consts::PI / 180.0;

/// Scenario A: `phi = theta = 17 deg`, everything else 0 (state layout of [`crate::State`]).
const A_INITIAL_STATE: [f64; 12] = {
    let mut x = [0.0; 12];
    x[idx::PHI] = 17.0 * DEG;
    x[idx::THETA] = 17.0 * DEG;
    x
};

/// Scenarios B and C: at rest at `(x, y, z) = (3, 3, 0)` m, level.
const BC_INITIAL_STATE: [f64; 12] = {
    let mut x = [0.0; 12];
    x[idx::X] = 3.0;
    x[idx::Y] = 3.0;
    x
};

/// Scenario B's turning points `(x, y, z)` \[m\].
const B_WAYPOINTS_M: [[f64; 3]; 5] = [
    [3.0, 3.0, 0.0],
    [5.0, 3.0, 1.25],
    [5.0, 5.0, 2.5],
    [7.0, 5.0, 3.75],
    [7.0, 7.0, 5.0],
];

/// A scenario's data: what the specification says about it (docs/decisions.md SC-A..SC-C).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioSpec {
    /// Which scenario this is.
    pub scenario: Scenario,
    /// Initial plant state in the layout of [`crate::State`] (eq 3; rad, rad/s, m, m/s).
    pub initial_state: [f64; 12],
    /// The position reference.
    pub reference: ReferenceSpec,
    /// Flight duration \[s\].
    pub duration_s: f64,
    /// Whether the horizontal position loop (eq 19, 20) is closed; `false`
    /// holds level attitude (scenario A, paper Fig 5).
    pub horizontal_loop: bool,
}

/// A position reference `(x, y, z)` as plain data (the controller's
/// `Trajectory` is built from it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceSpec {
    /// Constant position.
    Hold {
        /// The position held `(x, y, z)` \[m\].
        pos_m: [f64; 3],
    },
    /// Minimum-jerk segments of `segment_s` \[s\] between consecutive
    /// waypoints \[m\], starting at `start_s` \[s\].
    MinJerk {
        /// The points passed through, in order, `(x, y, z)` \[m\].
        waypoints_m: &'static [[f64; 3]],
        /// When the first segment starts \[s\].
        start_s: f64,
        /// Duration of each segment \[s\].
        segment_s: f64,
    },
    /// `from_m` \[m\] before `at_s` \[s\], `to_m` \[m\] from then on.
    Step {
        /// The position before the step `(x, y, z)` \[m\].
        from_m: [f64; 3],
        /// The position from the step on `(x, y, z)` \[m\].
        to_m: [f64; 3],
        /// When the step happens \[s\].
        at_s: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalog_matches_the_specification() {
        let a = Scenario::A.spec();
        assert_eq!(a.initial_state[idx::PHI], 17f64.to_radians());
        assert_eq!(a.initial_state[idx::THETA], 17f64.to_radians());
        assert_eq!(a.duration_s, 5.0);
        assert!(!a.horizontal_loop);
        let b = Scenario::B.spec();
        let ReferenceSpec::MinJerk {
            waypoints_m,
            start_s,
            segment_s,
        } = b.reference
        else {
            panic!("B is a minimum-jerk tour");
        };
        // Arrives at 1 + 4 * 8 = 33 s (docs/decisions.md SC-B).
        assert_eq!(start_s + segment_s * (waypoints_m.len() - 1) as f64, 33.0);
        assert_eq!(waypoints_m.first(), Some(&[3.0, 3.0, 0.0]));
        assert_eq!(waypoints_m.last(), Some(&[7.0, 7.0, 5.0]));
        for s in Scenario::ALL {
            assert_eq!(s.spec().scenario, s);
            assert_eq!(s.name().parse::<Scenario>(), Ok(s));
            assert_eq!(s.name().to_lowercase().parse::<Scenario>(), Ok(s));
        }
        assert!("D".parse::<Scenario>().is_err());
    }
}
