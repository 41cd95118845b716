//! A controller that misbehaves on purpose, for the fault tests
//! (`tests/tests/e2e/faults.rs`): it holds a level hover (zero torques,
//! thrust `m g`) and malforms its command of tick `ROGUE_AT` (default 10)
//! as `ROGUE_MODE` says: `nan` (non-finite inputs), `wrong_run` (another run
//! id in the header), `wrong_protocol` (another protocol version in the
//! header). Written on the low-level [`Step`] (a `Law` cannot reach the
//! header), which also keeps that API exercised by an external program.

use std::process::ExitCode;

use quad_wire::controller::Job;
use quad_wire::stage::{self, Fault, JobError, Role, StageError, Step};
use quad_wire::wire::{self, who, CommandMsg, EstimateMsg};

#[derive(Clone, Copy)]
enum Mode {
    Nan,
    WrongRun,
    WrongProtocol,
}

struct Rogue {
    hover_n: f64,
    slot: u32,
    standby: bool,
    mode: Mode,
    at: u64,
}

impl Step for Rogue {
    type In = EstimateMsg;
    type Out = CommandMsg;
    const WHO: u32 = who::CONTROLLER;

    fn role(&self) -> Role {
        Role::Controller {
            slot: self.slot,
            standby: self.standby,
        }
    }

    fn step(&mut self, e: &EstimateMsg, out: &mut CommandMsg) -> Result<(), Fault> {
        out.u = [0.0, 0.0, 0.0, self.hover_n];
        if e.header.tick == self.at {
            match self.mode {
                Mode::Nan => out.u[0] = f64::NAN,
                Mode::WrongRun => out.header.run_id ^= 0x5a5a,
                Mode::WrongProtocol => out.header.protocol = wire::PROTOCOL_VERSION + 98,
            }
        }
        Ok(())
    }
}

fn refused(what: String) -> StageError {
    JobError::Refused(what.into()).into()
}

fn main() -> ExitCode {
    stage::serve("rogue-controller", |_| {
        let job = Job::read()?;
        let mode = match std::env::var("ROGUE_MODE").unwrap_or_default().as_str() {
            "nan" => Mode::Nan,
            "wrong_run" => Mode::WrongRun,
            "wrong_protocol" => Mode::WrongProtocol,
            other => return Err(refused(format!("unknown ROGUE_MODE `{other}`"))),
        };
        let at = match std::env::var("ROGUE_AT") {
            Ok(v) => v
                .parse()
                .map_err(|e| refused(format!("ROGUE_AT `{v}`: {e}")))?,
            Err(_) => 10,
        };
        Ok(Rogue {
            hover_n: job.params.mass_kg * job.params.gravity_mps2,
            slot: job.slot,
            standby: job.takeover_tick.is_some(),
            mode,
            at,
        })
    })
}
