//! Hot swap of the control law at a tick boundary: the stand-by controller
//! starts ahead of its tick, watches the active one's commands, and the
//! orchestrator routes tick `s` to it (`Header::route`); the old controller
//! sees the other route and exits by itself.

use super::error::PipelineError;
use super::ports::Ports;
use super::spawner::{wait_connected, ControllerPlan};
use super::tick::TickLoop;
use quad_flight::config::FlightConfig;

/// The stand-by controller starts this long before it takes over \[s].
const STANDBY_LEAD_S: f64 = 0.2;

/// How many ticks of `dt_s` [s] the stand-by starts ahead of its tick.
pub(super) fn lead_ticks(dt_s: f64) -> u64 {
    ((STANDBY_LEAD_S / dt_s).round() as u64).max(1)
}

/// A planned swap and how far it got.
pub(super) struct SwapPlan {
    /// The first tick flown by the new law.
    tick: u64,
    /// The stand-by starts this many ticks before `tick`.
    lead: u64,
    /// After the swap: the built-in law switched to, or the external program.
    to: ControllerPlan,
    pub(super) standby_started: bool,
}

impl SwapPlan {
    pub(super) fn new(cfg: &FlightConfig) -> Option<Self> {
        let sw = cfg.swap.as_ref()?;
        Some(SwapPlan {
            tick: sw.tick(cfg.dt_s),
            lead: lead_ticks(cfg.dt_s),
            to: ControllerPlan {
                kind: sw.to.unwrap_or(cfg.controller),
                slot: 1,
                external: sw.to_cmd.is_some(),
            },
            standby_started: false,
        })
    }

    /// The first tick flown by the new law.
    pub(super) fn tick(&self) -> u64 {
        self.tick
    }
}

impl TickLoop<'_> {
    /// Before tick `k`: start the stand-by ahead of its tick, make sure it is
    /// connected before tick `s - 1` is sent (so that it sees the command of
    /// `s - 1`), and route tick `s` to it.
    pub(super) fn swap_before_tick(&mut self, k: u64) -> Result<(), PipelineError> {
        let Some(sw) = &self.swap else {
            return Ok(());
        };
        let (s, lead, to, started) = (sw.tick, sw.lead, sw.to, sw.standby_started);
        let all_four = |p: &Ports| p.missing(4);
        if !started && k + lead >= s {
            // The command service admits two publishers: the active and the stand-by controller.
            self.resend = None;
            self.spawner.controller(self.children, to, None, Some(s))?;
            if let Some(sw) = &mut self.swap {
                sw.standby_started = true;
            }
            if self.schedule.is_some() {
                // Real time: no tick until the stand-by has opened all its ports. It
                // subscribes to the estimates first; estimates queued while it still
                // opens the rest overflowed its buffer and failed the estimator (seen
                // at 1 kHz on a loaded machine). Lockstep reaches tick s - 1 (and
                // waits there) before the stand-by is even up.
                wait_connected(&self.ports, self.children, self.connect_timeout, &all_four)?;
            }
        }
        if k + 1 == s && self.plan.slot == 0 {
            wait_connected(&self.ports, self.children, self.connect_timeout, &all_four)?;
        }
        if k == s && self.plan.slot == 0 {
            self.plan = to;
            // From this tick the old controller sees another route and exits by itself.
            self.children.retire("controller");
            self.children.rename("controller (stand-by)", "controller");
        }
        Ok(())
    }
}
