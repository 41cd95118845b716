//! The orchestrator's own ports on the run's services, and taking the
//! samples of one tick from them.

use std::time::{Duration, Instant};

use quad_wire::transport::{self, Inbox, Node, RunServices, TransportError, WaitStrategy};
use quad_wire::wire::{
    self, CommandMsg, EstimateMsg, MeasurementMsg, RunLimits, TelemetryMsg, TickMsg,
};

use quad_flight::Row;

use quad_latency::{Recorder, SequenceCheck};

/// The orchestrator's ports.
pub(super) struct Ports {
    pub(super) ticks: transport::Outbox<TickMsg>,
    pub(super) meas: Inbox<MeasurementMsg>,
    pub(super) est: Inbox<EstimateMsg>,
    pub(super) cmd: Inbox<CommandMsg>,
    /// The observers' lossy copy of every completed tick.
    telemetry: transport::Outbox<TelemetryMsg>,
    pub(super) node: Node,
    // Last: the services outlive the ports opened on them.
    _services: RunServices,
}

impl Ports {
    /// Create the run's services with `limits` (exactly the run's processes
    /// may attach), then open the orchestrator's own ports on them.
    pub(super) fn open(
        run_id: u64,
        limits: &RunLimits,
        event: transport::WakeEvent,
    ) -> Result<Self, TransportError> {
        let node = Node::new(run_id, "orchestrator", event)?;
        let services = node.create_services(limits)?;
        let telemetry = node.outbox()?;
        Ok(Ports {
            ticks: node.outbox()?,
            meas: node.inbox().polled().open()?,
            est: node.inbox().polled().open()?,
            cmd: node.inbox().open()?,
            telemetry,
            node,
            _services: services,
        })
    }

    /// Publish a completed tick's row for the observers (lossy: never fails
    /// the run; an observer that reads too slowly loses its oldest samples).
    pub(super) fn publish_telemetry(&self, row: &Row) {
        if self.telemetry.subscribers() == 0 {
            return; // no observer: one shared-memory read per tick, nothing sent
        }
        let m = crate::telemetry::message(row, self.node.run_id());
        let _ = self.telemetry.send(m);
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
        self.node.terminated()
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
