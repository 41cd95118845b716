//! The controller process: on estimate `k`, step the law (NSMC, SMC or PID)
//! with the reference at `t_k`, publish the command. A
//! [`quad_wire::controller::Law`] over the `controller` library:
//! `quad_wire::controller::serve` evaluates the reference and speaks the
//! protocol, hot-swap routing included. Any program that follows the same
//! protocol can replace it (`--controller-cmd`).

use std::process::ExitCode;

use quad_common::CONTROLLER_STATE_LEN;
use quad_controller::job::{self, ControllerJob};
use quad_controller::Controller;
use quad_wire::controller::{Command, Estimate, Law, Reference};
use quad_wire::wire::CommandMsg;
use quad_wire::{Fault, JobError, StageError};

struct Builtin(Controller);

impl Law for Builtin {
    fn step(&mut self, est: &Estimate, reference: &Reference) -> Result<Command, Fault> {
        Ok(self.0.step(est, reference))
    }

    /// Take over from the previous tick's command of the controller being replaced.
    fn take_over(&mut self, k: u64, last_seen: Option<&CommandMsg>) -> Result<(), Fault> {
        match last_seen {
            Some(c) if k > 0 && c.header.tick == k - 1 => {
                self.0
                    .restore(job::handover(&job::state_from_wire(&c.state)));
                Ok(())
            }
            _ => Err(Fault::internal(format!(
                "cannot take over at tick {k}: the command of tick {} was not seen",
                k.saturating_sub(1)
            ))),
        }
    }

    fn snapshot(&self) -> Option<[f64; CONTROLLER_STATE_LEN]> {
        Some(job::state_to_wire(&self.0.snapshot()))
    }
}

fn main() -> ExitCode {
    quad_wire::controller::serve("controller", |job| {
        if let Some(a) = job.args.first() {
            return Err(StageError::Args(format!("unknown argument `{a}`")));
        }
        let job: ControllerJob = job.parse()?;
        job.control
            .validate()
            .map_err(|e| JobError::Invalid(e.within("control")))?;
        let mut ctl = Controller::new(job.kind, &job.control, &job.params, job.dt_s);
        if let Some(s) = job.resume {
            ctl.restore(s);
        }
        Ok(Builtin(ctl))
    })
}
