//! The pipeline's own options (`[pipeline]`, used by `launch` and `bench`;
//! `sim` ignores them): core placement, wait strategies, real-time rate,
//! deadlines and what to do when a stage fails.

use std::fmt;
use std::path::PathBuf;

use quad_common::wait::WaitStrategy;
use quad_common::ConfigError;
use serde::{Deserialize, Serialize};

use super::shape::{CpuBudget, EventChoice, PlacementChoice};

/// What `launch` does when a stage process dies or hangs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FailurePolicy {
    /// Stop the run, keep the results up to the last completed tick, exit non-zero.
    #[default]
    Stop,
    /// Restart the stage processes from the last completed tick's snapshots and fly on.
    Restart,
}

/// Which core each process of the pipeline is pinned to, in the order
/// orchestrator, plant, estimator, controller. Written as a preset name or
/// as four comma-separated cores (`-` for "not pinned"), e.g. `0,1,1,1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Placement {
    /// The core of orchestrator, plant, estimator and controller (`None`: not pinned).
    pub cores: [Option<usize>; 4],
}

impl Placement {
    /// The named presets, as used by `orchestrator bench`.
    pub const PRESETS: [(&'static str, [Option<usize>; 4]); 4] = [
        ("one-core", [Some(0), Some(0), Some(0), Some(0)]),
        ("orch-alone", [Some(0), Some(1), Some(1), Some(1)]),
        ("alternate", [Some(0), Some(1), Some(0), Some(1)]),
        ("unpinned", [None, None, None, None]),
    ];

    /// The preset name, if this is one.
    pub fn preset_name(&self) -> Option<&'static str> {
        Self::PRESETS
            .iter()
            .find(|(_, c)| *c == self.cores)
            .map(|(n, _)| *n)
    }

    /// Highest core used.
    pub fn max_core(&self) -> Option<usize> {
        self.cores.iter().flatten().copied().max()
    }
}

impl Default for Placement {
    fn default() -> Self {
        Placement {
            cores: Self::PRESETS[0].1,
        }
    }
}

impl TryFrom<String> for Placement {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<Placement> for String {
    fn from(p: Placement) -> String {
        p.to_string()
    }
}

impl fmt::Display for Placement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(n) = self.preset_name() {
            return write!(f, "{n}");
        }
        let parts: Vec<String> = self
            .cores
            .iter()
            .map(|c| c.map_or("-".to_string(), |c| c.to_string()))
            .collect();
        write!(f, "{}", parts.join(","))
    }
}

impl std::str::FromStr for Placement {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if let Some((_, c)) = Self::PRESETS.iter().find(|(n, _)| *n == s) {
            return Ok(Placement { cores: *c });
        }
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != 4 {
            let names: Vec<&str> = Self::PRESETS.iter().map(|(n, _)| *n).collect();
            return Err(format!(
                "`{s}` is neither a preset ({}) nor four cores for orchestrator,plant,estimator,controller",
                names.join(", ")
            ));
        }
        let mut cores = [None; 4];
        for (i, p) in parts.iter().enumerate() {
            cores[i] = match *p {
                "-" => None,
                v => Some(
                    v.parse::<usize>()
                        .map_err(|_| format!("`{v}` is not a core number"))?,
                ),
            };
        }
        Ok(Placement { cores })
    }
}

/// Wait strategies as written in the config: one for every process
/// (`block`, `spin`, `yield`, `hybrid`, `hybrid:<us>`), or four comma-separated, for
/// orchestrator, plant, estimator, controller (e.g. `spin,block,block,block`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Wait(pub [WaitStrategy; 4]);

impl Wait {
    /// The same strategy for every process.
    pub fn all(w: WaitStrategy) -> Self {
        Wait([w; 4])
    }
}

impl TryFrom<String> for Wait {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::str::FromStr for Wait {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        match parts.len() {
            1 => Ok(Wait::all(parts[0].parse()?)),
            4 => {
                let mut w = [WaitStrategy::Block; 4];
                for (i, p) in parts.iter().enumerate() {
                    w[i] = p.parse()?;
                }
                Ok(Wait(w))
            }
            _ => Err(format!(
                "`{s}`: give one wait strategy, or four (orchestrator,plant,estimator,controller)"
            )),
        }
    }
}

impl fmt::Display for Wait {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.iter().all(|w| *w == self.0[0]) {
            write!(f, "{}", self.0[0])
        } else {
            let v: Vec<String> = self.0.iter().map(|w| w.to_string()).collect();
            write!(f, "{}", v.join(","))
        }
    }
}

impl From<Wait> for String {
    fn from(w: Wait) -> String {
        w.to_string()
    }
}

/// How the orchestrator waits for the deadline of the next real-time tick
/// (`pipeline.rt_clock`, `--rt-clock`). The stages wait for their input with
/// their own [`Wait`] strategy whatever this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum RtClock {
    /// `sleep`: an absolute timer sleep to the deadline (`clock_nanosleep`,
    /// timer slack 1 ns); costs nothing between ticks, starts late by the
    /// machine's wake-up latency.
    Sleep,
    /// `spin`: busy-wait on CLOCK_MONOTONIC the whole period: a core busy
    /// all the time, the tick starts within a clock read of its deadline.
    Spin,
    /// `hybrid[:us]`: a timer sleep to `spin_us` before the deadline, then a
    /// busy wait (`hybrid` alone: [`RtClock::HYBRID_SPIN_US`]).
    Hybrid {
        /// How long before the deadline the busy wait starts \[us\].
        spin_us: u64,
    },
}

impl RtClock {
    /// Spin window of a bare `hybrid` \[us\] (the earlier `rt_spin_us` default).
    pub const HYBRID_SPIN_US: u64 = 200;

    /// How long before each deadline the wait stops sleeping and spins \[ns\],
    /// for a period of `period_ns` (`spin`: all of it).
    pub fn spin_ns(self, period_ns: u64) -> u64 {
        match self {
            RtClock::Sleep => 0,
            RtClock::Spin => period_ns,
            RtClock::Hybrid { spin_us } => spin_us.saturating_mul(1000),
        }
    }
}

impl fmt::Display for RtClock {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RtClock::Sleep => write!(f, "sleep"),
            RtClock::Spin => write!(f, "spin"),
            RtClock::Hybrid { spin_us } => write!(f, "hybrid:{spin_us}"),
        }
    }
}

/// `sleep | spin | hybrid | hybrid:<us>`.
impl std::str::FromStr for RtClock {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "sleep" => Ok(RtClock::Sleep),
            "spin" => Ok(RtClock::Spin),
            "hybrid" => Ok(RtClock::Hybrid {
                spin_us: Self::HYBRID_SPIN_US,
            }),
            other => match other.strip_prefix("hybrid:") {
                Some(us) => us
                    .parse::<u64>()
                    .map(|spin_us| RtClock::Hybrid { spin_us })
                    .map_err(|e| format!("`{other}`: bad microseconds ({e})")),
                None => Err(format!(
                    "`{other}`: expected sleep, spin, hybrid or hybrid:<us>"
                )),
            },
        }
    }
}

impl TryFrom<String> for RtClock {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<RtClock> for String {
    fn from(c: RtClock) -> String {
        c.to_string()
    }
}

/// The pipeline's own options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Cores of orchestrator, plant, estimator, controller, or `auto`
    /// (the default: the fastest shape measured on this machine, see
    /// `quad_pipeline::shape`).
    pub placement: PlacementChoice,
    /// Which iceoryx2 event wakes a blocked receiver: `auto` (futex when
    /// every stage is this project's program, socket with an outside stage).
    pub event: EventChoice,
    /// Real time with `placement = "auto"`: may the stages poll between
    /// ticks (`busy`: `yield` shapes are candidates too) or must they sleep
    /// (`idle`, the default: `block`, or `ahead`, which polls only in a
    /// window of a few lead lengths around each sample's due time)?
    pub cpu_budget: CpuBudget,
    /// How every process waits for its next sample. Default `yield` (all on
    /// core 0): in lockstep a faster tick than `block` on the machines
    /// measured (docs/performance.md, "Wait strategies"). In real time the default is
    /// `ahead` (each process sleeps until shortly before its next sample is
    /// due, then polls: docs/iceoryx2.md, "The `ahead` wait"); `ahead` needs `rate_hz`.
    pub wait: Wait,
    /// Real-time tick rate \[Hz\]; absent: lockstep (next tick as soon as the last command arrives).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// How long the stages may take to start and connect \[ms\].
    pub connect_timeout_ms: u64,
    /// Deadline for one tick's chain (tick to command) before the run is
    /// declared failed \[ms\]: how long a hung stage goes unnoticed. A stage
    /// that dies is noticed within 10 ms regardless (its process status is
    /// polled). Default 500: a shared machine can stall a process for tens
    /// of milliseconds.
    pub tick_timeout_ms: u64,
    /// Real time: how the orchestrator waits for each tick's deadline.
    pub rt_clock: RtClock,
    /// Replaced by `rt_clock = "hybrid:<us>"`; refused with that hint when set.
    #[serde(default, skip_serializing)]
    pub rt_spin_us: Option<u64>,
    /// SCHED_FIFO priority (1-99) for every process of the pipeline, when the
    /// machine grants it (one warning line per process naming what was refused
    /// otherwise, never a failure). Absent: the normal scheduler.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rt_priority: Option<u32>,
    /// Lock every process's memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`)
    /// when permitted (a warning otherwise). Default: on with `rt_priority`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mlock: Option<bool>,
    /// Folder holding the stage binaries; default: next to the orchestrator's executable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage_dir: Option<PathBuf>,
    /// Run this command (program and arguments, split at whitespace) as the
    /// controller process instead of the built-in one. It must speak the stage protocol.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_cmd: Option<String>,
    /// What to do when a stage process dies or hangs.
    pub on_stage_failure: FailurePolicy,
    /// With `restart`: how many restarts a run may take before it gives up.
    pub max_restarts: u32,
    /// When the machine-stall probe runs (`quad_pipeline::probe`): `auto` in real-time runs and bench rows.
    pub stall_probe: StallProbeWhen,
    /// Cores the stall probe spins on; default: the online cores no pipeline
    /// process is pinned to (a probe on a pipeline core steals it from the stages).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stall_probe_cores: Option<Vec<usize>>,
    /// A gap in the probe's clock reads longer than this is a machine stall \[us\].
    pub stall_threshold_us: u64,
    /// Real time: a tick leaving later than this after its deadline is a late start \[us\].
    pub late_start_us: u64,
    /// Real time: a run whose deadline misses exceed this fraction of its
    /// ticks did not hold real time (`launch` says so in one line, and exits
    /// 3 with `--require-realtime`). 0..=1; default 0.01.
    pub max_miss_rate: f64,
    /// How long the run measures its floor (a raw one-hop ping-pong with
    /// its placement and wait strategies) before the first tick \[ms\]; 0:
    /// not measured (budgets relative to the floor then cannot be checked).
    pub floor_ms: u64,
}

/// When `launch` runs the machine-stall probe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StallProbeWhen {
    /// In real-time runs (and in `bench`, which asks for it).
    #[default]
    Auto,
    /// In every run, lockstep too.
    On,
    /// Never.
    Off,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            placement: PlacementChoice::Auto,
            event: EventChoice::Auto,
            cpu_budget: CpuBudget::Idle,
            // Lockstep: yield on one core, the fastest with one core busy
            // (docs/performance.md, "Wait strategies"). Real time: ahead unless told otherwise (load.rs).
            wait: Wait::all(WaitStrategy::Yield),
            rate_hz: None,
            connect_timeout_ms: 5000,
            tick_timeout_ms: 500,
            stage_dir: None,
            controller_cmd: None,
            on_stage_failure: FailurePolicy::Stop,
            max_restarts: 3,
            // Busy-wait the whole period: on a quiet machine the best jitter and
            // the fewest misses at 1 kHz (docs/performance.md, "Wait strategies"); it costs one core.
            rt_clock: RtClock::Spin,
            rt_spin_us: None,
            rt_priority: None,
            mlock: None,
            stall_probe: StallProbeWhen::Auto,
            stall_probe_cores: None,
            stall_threshold_us: 10,
            late_start_us: 20,
            max_miss_rate: 0.01,
            floor_ms: 100,
        }
    }
}

/// Fastest real-time rate accepted \[Hz\]: a period below 50 us is shorter
/// than the chain's four hops plus compute on any machine this was measured
/// on (lockstep p50 about 20 us on a 2-core VM); use lockstep instead.
pub const MAX_RATE_HZ: f64 = 20_000.0;

impl PipelineConfig {
    /// Whether the processes lock their memory: `mlock`, by default on with `rt_priority`.
    pub fn mlock(&self) -> bool {
        self.mlock.unwrap_or(self.rt_priority.is_some())
    }

    /// Refuse values that cannot run, naming the field (below `pipeline`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some(r) = self.rate_hz {
            quad_common::validate::positive("rate_hz", r)?;
            if r > MAX_RATE_HZ {
                return Err(ConfigError::new(
                    "rate_hz",
                    format!("{r} Hz (period {:.1} us) is faster than the chain can run; at most {MAX_RATE_HZ} Hz, or leave it out for lockstep", 1e6 / r),
                ));
            }
        }
        if self.rate_hz.is_none() && self.wait.0.iter().any(|w| w.is_ahead()) {
            return Err(ConfigError::new(
                "wait",
                format!(
                    "`{}`: `ahead` waits for the next tick of a real-time run; it needs \
                     rate_hz (in lockstep the next sample follows at once: use yield or block)",
                    self.wait
                ),
            ));
        }
        if let Some(us) = self.rt_spin_us {
            return Err(ConfigError::new(
                "rt_spin_us",
                format!("was replaced by pipeline.rt_clock: write rt_clock = \"hybrid:{us}\" (or \"spin\" to busy-wait the whole period, \"sleep\" for no spinning)"),
            ));
        }
        if let Some(pr) = self.rt_priority {
            if !(1..=99).contains(&pr) {
                return Err(ConfigError::new(
                    "rt_priority",
                    format!("{pr}: a SCHED_FIFO priority is 1..=99"),
                ));
            }
        }
        if self.stall_threshold_us == 0 {
            return Err(ConfigError::new("stall_threshold_us", "must be > 0"));
        }
        if !(0.0..=1.0).contains(&self.max_miss_rate) {
            return Err(ConfigError::new(
                "max_miss_rate",
                format!("{}: a fraction of the ticks, 0..=1", self.max_miss_rate),
            ));
        }
        if self.floor_ms > 10_000 {
            return Err(ConfigError::new(
                "floor_ms",
                format!("{} ms: at most 10 000 (100 is plenty)", self.floor_ms),
            ));
        }
        if self.tick_timeout_ms == 0 {
            return Err(ConfigError::new("tick_timeout_ms", "must be > 0"));
        }
        if self.connect_timeout_ms == 0 {
            return Err(ConfigError::new("connect_timeout_ms", "must be > 0"));
        }
        if let Some(c) = &self.controller_cmd {
            if c.split_whitespace().next().is_none() {
                return Err(ConfigError::new("controller_cmd", "is empty"));
            }
        }
        Ok(())
    }
}
