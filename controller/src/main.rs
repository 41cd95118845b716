//! The controller process: on estimate `k`, evaluate the reference at
//! `t_k`, step the law (NSMC, SMC or PID), publish the command. A thin shell
//! over the `controller` library; see `quad_common::stage`. Any program
//! that follows the same protocol can replace it (`--controller-cmd`).

use std::process::ExitCode;

use controller::job::ControllerJob;
use controller::Controller;
use quad_common::stage::{self, Stage, StageError};
use quad_common::wire::{self, error_code, stage as who, CommandMsg, EstimateMsg, Header};

fn main() -> ExitCode {
    stage::main("controller", run)
}

fn run(st: &Stage) -> Result<(), StageError> {
    let job: ControllerJob = stage::read_job().map_err(StageError::Other)?;
    job.control
        .validate()
        .map_err(|e| StageError::Other(e.within("control").to_string()))?;
    let mut ctl = Controller::new(job.kind, &job.control, &job.params, job.dt_s);
    if let Some(s) = job.resume {
        ctl.restore(s);
    }
    // A stand-by controller (hot swap) watches the active one's commands to
    // take over its state; it is not in the lockstep chain and may lag while
    // it starts, so its queues are deep, and it subscribes to the estimates last.
    let standby_in = match job.takeover_tick {
        Some(_) => Some(st.node.inbox_polled_watcher::<CommandMsg>()?),
        None => None,
    };
    let out = st.outbox::<CommandMsg>()?;
    let est_in = if job.takeover_tick.is_some() {
        st.node.inbox_watcher::<EstimateMsg>()?
    } else {
        st.node.inbox::<EstimateMsg>()?
    };
    let mut active = job.takeover_tick.is_none();
    let mut last_seen: Option<CommandMsg> = None;
    loop {
        let e = st.recv(&est_in)?;
        let recv_ns = wire::monotonic_ns();
        let k = e.header.tick;
        if let Some(inbox) = &standby_in {
            // Drain every tick so the active controller's sends never overflow our queue.
            while let Some(c) = inbox.try_recv()? {
                last_seen = Some(c);
            }
        }
        let mut msg = CommandMsg {
            header: Header::answering(&e.header, who::CONTROLLER),
            ..Default::default()
        };
        msg.header.recv_ns = recv_ns;
        if e.header.route != job.slot {
            if active {
                // Swapped out: the orchestrator routes this tick to another controller.
                return Ok(());
            }
            if e.header.is_stop() || e.header.is_error() {
                return Ok(());
            }
            continue;
        }
        if e.header.is_stop() || e.header.is_error() {
            msg.header.forward_flags(&e.header);
            out.send(msg)?;
            return if e.header.is_error() {
                Err(StageError::Other(format!(
                    "upstream error at tick {k}; stopping"
                )))
            } else {
                Ok(())
            };
        }
        if !active {
            // Take over: the previous tick's command of the controller being replaced.
            let prev = match last_seen {
                Some(c) if k > 0 && c.header.tick == k - 1 => c,
                _ => {
                    msg.header.set_error(who::CONTROLLER, error_code::INTERNAL);
                    let _ = out.send(msg);
                    return Err(StageError::Other(format!(
                        "cannot take over at tick {k}: the command of tick {} was not seen",
                        k.saturating_sub(1)
                    )));
                }
            };
            ctl.restore(controller::job::handover(
                &controller::job::state_from_wire(&prev.state),
            ));
            active = true;
        }
        if !e.is_finite() {
            msg.header.set_error(who::CONTROLLER, error_code::MALFORMED);
            let _ = out.send(msg);
            return Err(StageError::Other(format!(
                "estimate of tick {k} has non-finite values"
            )));
        }
        let r = job.reference.eval(quad_common::tick_time(k, job.dt_s));
        let c = ctl.step(&e.estimate(), &r);
        msg.set(&c);
        msg.state = controller::job::state_to_wire(&ctl.snapshot());
        msg.header.compute_ns = stage::since(recv_ns);
        out.send(msg)?;
    }
}
