//! The controller process: on estimate `k`, evaluate the reference at
//! `t_k`, step the law (NSMC, SMC or PID), publish the command. A [`Step`]
//! over the `controller` library; `quad_wire::stage` speaks the protocol,
//! hot-swap routing included. Any program that follows the same protocol
//! can replace it (`--controller-cmd`).

use std::process::ExitCode;

use controller::job::{self, ControllerJob};
use controller::Controller;
use quad_wire::stage::{self, Fault, Role, StageError, Step};
use quad_wire::wire::{stage as who, CommandMsg, EstimateMsg};

struct ControllerStep {
    ctl: Controller,
    job: ControllerJob,
}

impl Step for ControllerStep {
    type In = EstimateMsg;
    type Out = CommandMsg;
    const WHO: u32 = who::CONTROLLER;

    fn role(&self) -> Role {
        Role::Controller {
            slot: self.job.slot,
            standby: self.job.takeover_tick.is_some(),
        }
    }

    /// Take over from the previous tick's command of the controller being replaced.
    fn take_over(&mut self, k: u64, last_seen: Option<&CommandMsg>) -> Result<(), Fault> {
        match last_seen {
            Some(c) if k > 0 && c.header.tick == k - 1 => {
                self.ctl
                    .restore(job::handover(&job::state_from_wire(&c.state)));
                Ok(())
            }
            _ => Err(Fault::internal(format!(
                "cannot take over at tick {k}: the command of tick {} was not seen",
                k.saturating_sub(1)
            ))),
        }
    }

    fn step(&mut self, e: &EstimateMsg, out: &mut CommandMsg) -> Result<(), Fault> {
        let k = e.header.tick;
        if !e.is_finite() {
            return Err(Fault::malformed(format!(
                "estimate of tick {k} has non-finite values"
            )));
        }
        let r = self
            .job
            .reference
            .eval(quad_common::tick_time(k, self.job.dt_s));
        out.set(&self.ctl.step(&e.estimate(), &r));
        out.state = job::state_to_wire(&self.ctl.snapshot());
        Ok(())
    }
}

fn main() -> ExitCode {
    stage::serve("controller", |_| {
        let job: ControllerJob = stage::read_job()?;
        job.control
            .validate()
            .map_err(|e| StageError::Job(e.within("control").to_string()))?;
        let mut ctl = Controller::new(job.kind, &job.control, &job.params, job.dt_s);
        if let Some(s) = job.resume {
            ctl.restore(s);
        }
        Ok(ControllerStep { ctl, job })
    })
}
