//! The run's shape as written in the config, before `launch` settles it on
//! the machine it runs on: `pipeline.placement` (`auto` or fixed cores),
//! `pipeline.event` (which iceoryx2 event wakes a blocked receiver) and
//! `pipeline.cpu_budget` (what real-time `auto` may spend).

use std::fmt;

use quad_common::wait::WakeEvent;
use serde::{Deserialize, Serialize};

use super::pipeline::Placement;

/// `pipeline.placement`: `auto` (the default: `launch` measures the
/// candidate shapes before the first tick, or reads `orchestrator bench
/// --save`'s figures, and takes the fastest for the mode) or fixed cores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(try_from = "String", into = "String")]
pub enum PlacementChoice {
    /// Settled by `launch` on the machine it runs on.
    #[default]
    Auto,
    /// These cores.
    Fixed(Placement),
}

impl PlacementChoice {
    /// The fixed cores; `None` while `auto` is not settled (only `launch`
    /// settles it; `sim` and `compare` never pin).
    pub fn fixed(&self) -> Option<Placement> {
        match self {
            PlacementChoice::Auto => None,
            PlacementChoice::Fixed(p) => Some(*p),
        }
    }

    /// The cores of every process: fixed ones, or none pinned while `auto` is unsettled.
    pub fn cores(&self) -> [Option<usize>; 4] {
        self.fixed().map_or([None; 4], |p| p.cores)
    }
}

impl fmt::Display for PlacementChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlacementChoice::Auto => f.write_str("auto"),
            PlacementChoice::Fixed(p) => write!(f, "{p}"),
        }
    }
}

/// `auto`, a preset, or four cores.
impl std::str::FromStr for PlacementChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "auto" => Ok(PlacementChoice::Auto),
            other => other
                .parse::<Placement>()
                .map(PlacementChoice::Fixed)
                .map_err(|e| format!("{e}, or auto")),
        }
    }
}

impl TryFrom<String> for PlacementChoice {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<PlacementChoice> for String {
    fn from(p: PlacementChoice) -> String {
        p.to_string()
    }
}

impl From<Placement> for PlacementChoice {
    fn from(p: Placement) -> Self {
        PlacementChoice::Fixed(p)
    }
}

/// `pipeline.event`: `auto` (the default: the futex event when every stage
/// is one of this project's programs, the socket event when a stage is an
/// outside program, `controller_cmd` or `swap.to_cmd`, which may be a Python
/// controller: the iceoryx2 Python bindings speak only the socket event),
/// `socket` or `futex`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(try_from = "String", into = "String")]
pub enum EventChoice {
    /// Futex unless a stage is an outside program, then socket.
    #[default]
    Auto,
    /// This event.
    Fixed(WakeEvent),
}

impl fmt::Display for EventChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EventChoice::Auto => f.write_str("auto"),
            EventChoice::Fixed(e) => write!(f, "{e}"),
        }
    }
}

/// `auto | socket | futex`.
impl std::str::FromStr for EventChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "auto" => Ok(EventChoice::Auto),
            "socket" => Ok(EventChoice::Fixed(WakeEvent::Socket)),
            "futex" => Ok(EventChoice::Fixed(WakeEvent::Futex)),
            other => Err(format!("`{other}`: expected auto, socket or futex")),
        }
    }
}

impl TryFrom<String> for EventChoice {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<EventChoice> for String {
    fn from(e: EventChoice) -> String {
        e.to_string()
    }
}

/// `pipeline.cpu_budget` (`--cpu-budget`): what a real-time run's `auto`
/// placement may spend between ticks. Lockstep ignores it (it keeps the
/// cores busy by nature).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CpuBudget {
    /// The stages may poll (`yield`) between ticks: busy cores, a shorter tail.
    Busy,
    /// The stages block between ticks (cores idle but for the ticks). The
    /// default: the real-time default wait strategy is `block`.
    #[default]
    Idle,
}

impl fmt::Display for CpuBudget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CpuBudget::Busy => "busy",
            CpuBudget::Idle => "idle",
        })
    }
}

/// `busy | idle`.
impl std::str::FromStr for CpuBudget {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "busy" => Ok(CpuBudget::Busy),
            "idle" => Ok(CpuBudget::Idle),
            other => Err(format!("`{other}`: expected busy or idle")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_parse_and_print_back() {
        for s in ["auto", "one-core", "alternate", "0,1,-,1"] {
            let p: PlacementChoice = s.parse().expect(s);
            assert_eq!(p.to_string(), s);
        }
        assert_eq!(PlacementChoice::Auto.cores(), [None; 4]);
        let e = "fast".parse::<PlacementChoice>().expect_err("refused");
        assert!(e.contains("or auto"), "{e}");
        for s in ["auto", "socket", "futex"] {
            assert_eq!(s.parse::<EventChoice>().expect(s).to_string(), s);
        }
        assert!("pipe".parse::<EventChoice>().is_err());
        assert_eq!("busy".parse::<CpuBudget>(), Ok(CpuBudget::Busy));
        assert!("lazy".parse::<CpuBudget>().is_err());
    }
}
