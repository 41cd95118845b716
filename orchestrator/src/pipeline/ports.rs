//! The orchestrator's own ports on the run's services, and taking the
//! samples of one tick from them.

use std::time::{Duration, Instant};

use quad_wire::transport::{self, Inbox, Node, TransportError, WaitStrategy};
use quad_wire::wire::{self, CommandMsg, EstimateMsg, MeasurementMsg, TickMsg};

use crate::latency::{Recorder, SequenceCheck};

/// The orchestrator's ports.
pub(super) struct Ports {
    pub(super) ticks: transport::Outbox<TickMsg>,
    pub(super) meas: Inbox<MeasurementMsg>,
    pub(super) est: Inbox<EstimateMsg>,
    pub(super) cmd: Inbox<CommandMsg>,
    pub(super) node: Node,
}

impl Ports {
    pub(super) fn open(run_id: u64) -> Result<Self, TransportError> {
        let node = Node::new(run_id, "orchestrator")?;
        Ok(Ports {
            ticks: node.outbox()?,
            meas: node.inbox_polled()?,
            est: node.inbox_polled()?,
            cmd: node.inbox()?,
            node,
        })
    }

    /// Which part of the chain is not connected yet (`None`: all are).
    /// `cmd_subs` is 3 (plant, estimator, orchestrator), or 4 while a
    /// stand-by controller watches the commands (hot swap).
    pub(super) fn missing(&self, cmd_subs: usize) -> Option<&'static str> {
        if self.ticks.subscribers() < 1 || self.meas.publishers() < 1 {
            return Some("plant");
        }
        if self.meas.subscribers() < 2 || self.est.publishers() < 1 {
            return Some("estimator");
        }
        let controllers = cmd_subs - 2;
        if self.est.subscribers() < controllers + 1 || self.cmd.publishers() < controllers {
            return Some(if controllers > 1 {
                "the stand-by controller"
            } else {
                "controller"
            });
        }
        if self.cmd.subscribers() < cmd_subs {
            return Some("plant or estimator (command subscription)");
        }
        None
    }

    pub(super) fn interrupted(&self) -> bool {
        self.node.raw().wait(Duration::ZERO).is_err()
    }

    /// Throw away whatever an earlier chain left in the queues (before a restart).
    pub(super) fn drain(&self) {
        while let Ok(Some(_)) = self.meas.try_recv() {}
        while let Ok(Some(_)) = self.est.try_recv() {}
        while let Ok(Some(_)) = self.cmd.try_recv() {}
    }
}

/// Take the sample of `tick` from `inbox`, counting what the sequence check
/// finds; waits up to `patience` (it is normally already queued).
pub(super) fn take<T: wire::WireMsg + iceoryx2::prelude::ZeroCopySend>(
    inbox: &Inbox<T>,
    tick: u64,
    seq: &mut SequenceCheck,
    rec: &mut Recorder,
    patience: Duration,
) -> Result<Option<T>, TransportError> {
    let until = Instant::now() + patience;
    loop {
        match inbox.recv(WaitStrategy::Spin, Some(until))? {
            None => return Ok(None),
            Some(v) => {
                let h = v.header();
                let t = h.tick;
                // STOP/ERROR samples carry the tick they were issued at; do not count them.
                if h.flags == 0 {
                    rec.count(seq.observe(t));
                }
                if t == tick || h.flags != 0 {
                    return Ok(Some(v));
                }
            }
        }
    }
}
