//! The restart policy (`pipeline.on_stage_failure = "restart"`): when a
//! stage dies or hangs, every stage is restarted from the last completed
//! tick's snapshots (carried on the wire), and the flight goes on from the
//! failed tick, bit for bit as if nothing had happened.

use std::time::Duration;

use quad_wire::transport;
use quad_wire::wire::CommandMsg;

use super::error::PipelineError;
use super::ports::Ports;
use super::spawner::wait_connected;
use super::tick::{Sequences, TickLoop};
use crate::outcome::Restart;
use quad_flight::config::FailurePolicy;

impl TickLoop<'_> {
    /// Whether `e` is to be answered with a restart (policy and kind of failure).
    pub(super) fn restart_allowed(&self, e: &PipelineError) -> bool {
        self.cfg.pipeline.on_stage_failure == FailurePolicy::Restart && e.restartable()
    }

    /// Restart the chain at tick `k` after `e`; gives up after `max_restarts`.
    pub(super) fn restart(&mut self, k: u64, e: PipelineError) -> Result<(), PipelineError> {
        let done = self.out.restarts.len();
        if done as u32 >= self.cfg.pipeline.max_restarts {
            return Err(PipelineError::GaveUp {
                tick: k,
                restarts: done,
                last: Box::new(e),
            });
        }
        eprintln!("orchestrator: {e}; restarting the stages from tick {k}");
        self.out.restarts.push(Restart {
            tick: k,
            reason: e.to_string(),
        });
        self.children.stop(Duration::ZERO);
        transport::cleanup_dead_nodes();
        // Anything the old chain left in our queues is stale.
        self.ports.drain();
        let last = self.last;
        self.spawner.plant(self.children, last.as_ref())?;
        self.spawner.estimator(self.children, last.as_ref())?;
        self.spawner
            .controller(self.children, self.plan, last.as_ref(), None)?;
        if let Some(sw) = &mut self.swap {
            if k < sw.tick() {
                sw.standby_started = false;
            }
        }
        let three = |p: &Ports| p.missing(3);
        wait_connected(&self.ports, self.children, self.connect_timeout, &three)?;
        if let Some(l) = &last {
            self.resend_last_command(l.cmd)?;
        }
        self.seq = Sequences::starting_at(k);
        self.fresh = true;
        if let Some(s) = &mut self.schedule {
            // Real time resumes on a fresh schedule from this tick.
            s.resume_at(k);
        }
        Ok(())
    }

    /// The restarted plant and estimator resume at tick k - 1 and need its
    /// command to step to tick k, but it was published before they
    /// subscribed (history 0): hand it to them again. The publisher stays
    /// open until tick k is through, so the sample cannot vanish with it.
    fn resend_last_command(&mut self, cmd: CommandMsg) -> Result<(), PipelineError> {
        self.resend = None; // a previous restart's, if that one failed at once
        let o = self.ports.node.outbox::<CommandMsg>()?;
        o.send(cmd)?;
        self.resend = Some(o);
        // Our own copy of it is not a new command.
        while let Ok(Some(_)) = self.ports.cmd.try_recv() {}
        Ok(())
    }
}
