//! A controller in one screen: implement [`Law`] (one required method,
//! [`Law::step`]) and hand [`serve`] a function that builds it from the
//! [`Job`]. The library does the rest: the stage shell (arguments, parent
//! watch, pinning), the ports, the hot-swap slot, stand-by and take-over,
//! STOP/ERROR, and the reference of every tick (evaluated at `tick * dt_s`,
//! as the built-in controller does).
//!
//! ```no_run
//! use quad_wire::controller::{self, Command, Estimate, Law, Reference};
//! use quad_wire::Fault;
//!
//! /// Holds the reference height with a PD on z; level attitude, no torques.
//! struct Climb { mass_kg: f64, gravity_mps2: f64 }
//!
//! impl Law for Climb {
//!     fn step(&mut self, est: &Estimate, r: &Reference) -> Result<Command, Fault> {
//!         let az_mps2 = 4.0 * (r.pos[2] - est.pos[2]) - 4.0 * est.vel[2];
//!         let u4_n = self.mass_kg * (self.gravity_mps2 + az_mps2);
//!         Ok(Command { u: [0.0, 0.0, 0.0, u4_n], ..Command::default() })
//!     }
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     controller::serve("climb", |job| {
//!         Ok(Climb { mass_kg: job.params.mass_kg, gravity_mps2: job.params.gravity_mps2 })
//!     })
//! }
//! ```
//!
//! Run it with `orchestrator launch --controller-cmd "PATH ARGS..."` (or
//! `--swap-controller-at T --to-cmd "PATH ARGS..."`); its own arguments
//! (`ARGS`, without the stage options the orchestrator appends) are
//! [`Job::args`]. `examples/rust-controller/` in the repository is a
//! complete example and a template crate to copy into a repository of
//! one's own; the built-in `controller` binary runs on this too.
//! A program that needs the samples themselves (headers included)
//! implements [`crate::stage::Step`] instead.

use std::io::Read;
use std::process::ExitCode;

use serde::de::DeserializeOwned;
use serde::Deserialize;

pub use quad_common::{Command, Estimate, QuadParams, Reference, Trajectory};

use crate::stage::{self, Fault, JobError, Role, StageError, Step};
use crate::wire::{who, CommandMsg, EstimateMsg};
use quad_common::CONTROLLER_STATE_LEN;

/// A control law, as [`serve`] drives it: plain computation, no transport.
pub trait Law {
    /// One control tick: the estimate `est` of the tick and the reference
    /// `reference` at its time `tick * dt_s`. Returns the inputs
    /// `u = [u1, u2, u3, u4]` (eq 2: `u1..u3` are the torques \[N m\] divided by
    /// the arm `l` \[m\], i.e. \[N\]; `u4` the total thrust \[N\]), and, for the
    /// record, the sliding variables and the desired angles \[rad\] (zero if
    /// the law has none). A [`Fault`] ends the run, naming the tick.
    fn step(&mut self, est: &Estimate, reference: &Reference) -> Result<Command, Fault>;

    /// Hot swap: called once, before the first tick routed to this process
    /// when it was started as the stand-by (`tick` is that tick), with the
    /// last command of the controller it replaces (`None` if it saw none).
    /// The default starts from scratch.
    fn take_over(&mut self, _tick: u64, _last: Option<&CommandMsg>) -> Result<(), Fault> {
        Ok(())
    }

    /// The resume state published with every command (`CommandMsg::state`,
    /// what a controller that takes over from this one reads). `None`, the
    /// default, publishes what every law hands over: the command just given
    /// and its residual rotor speed `Omega` \[rad/s\] (eq 2), the rest zero.
    fn snapshot(&self) -> Option<[f64; CONTROLLER_STATE_LEN]> {
        None
    }
}

/// The controller's job, as the orchestrator hands it over (JSON on stdin):
/// the fields every controller needs, typed, and the whole document.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Control period \[s\].
    pub dt_s: f64,
    /// The quadrotor model (mass, arm, inertias, gravity, rotor constants).
    pub params: QuadParams,
    /// The position reference; [`serve`] evaluates it every tick.
    pub reference: Trajectory,
    /// Hot swap: the controller slot this process serves (`Header::route`).
    pub slot: u32,
    /// Hot swap: set when this process is the stand-by that takes over at this tick.
    pub takeover_tick: Option<u64>,
    /// The whole document (`kind`, `control`, `resume`, ...), see [`Job::parse`].
    pub raw: serde_json::Value,
    /// The controller's own command-line arguments, in order: those of
    /// `--controller-cmd "my-controller --kp 30"` after the program
    /// (`["--kp", "30"]`), without the stage options (whose names are
    /// reserved, see [`crate::stage::WITH_VALUE`]). Python: `self.args`.
    /// Set by [`serve`]; empty from [`Job::from_json`].
    pub args: Vec<String>,
}

/// The typed part of [`Job`]; other fields are left to [`Job::raw`].
#[derive(Deserialize)]
struct JobFields {
    dt_s: f64,
    params: QuadParams,
    reference: Trajectory,
    #[serde(default)]
    slot: u32,
    #[serde(default)]
    takeover_tick: Option<u64>,
}

impl Job {
    /// Read the job from standard input.
    pub fn read() -> Result<Self, JobError> {
        let mut text = String::new();
        std::io::stdin()
            .read_to_string(&mut text)
            .map_err(JobError::Read)?;
        Self::from_json(&text)
    }

    /// The job of a JSON document; refuses a non-positive `dt_s` and an invalid reference.
    pub fn from_json(text: &str) -> Result<Self, JobError> {
        let raw: serde_json::Value = serde_json::from_str(text).map_err(JobError::Parse)?;
        let f = JobFields::deserialize(&raw).map_err(JobError::Parse)?;
        quad_common::validate::positive("dt_s", f.dt_s)?;
        f.reference.validate().map_err(|e| e.within("reference"))?;
        Ok(Self {
            dt_s: f.dt_s,
            params: f.params,
            reference: f.reference,
            slot: f.slot,
            takeover_tick: f.takeover_tick,
            raw,
            args: Vec::new(),
        })
    }

    /// The whole document as `T` (e.g. the built-in controller's own job type).
    pub fn parse<T: DeserializeOwned>(&self) -> Result<T, JobError> {
        T::deserialize(&self.raw).map_err(JobError::Parse)
    }
}

/// What every law hands over (see [`Law::snapshot`]): `u` and its `Omega`.
pub fn handover_state(cmd: &Command, params: &QuadParams) -> [f64; CONTROLLER_STATE_LEN] {
    let mut w = [0.0; CONTROLLER_STATE_LEN];
    w[0..4].copy_from_slice(&cmd.u);
    w[4] = quad_common::mixing::residual_omega(cmd.u, params);
    w
}

/// Run the controller stage `name` with the law `build` makes from the
/// job and the controller's own arguments ([`Job::args`]); what the
/// binary's `main` returns (the exit code of the stage). `build` refuses
/// bad arguments with [`StageError::Args`] (exit 2, the message printed
/// as `NAME: error: ...`).
pub fn serve<L: Law>(name: &str, build: impl FnOnce(&Job) -> Result<L, StageError>) -> ExitCode {
    stage::serve(name, |st| {
        let mut job = Job::read()?;
        job.args = st.user_args.clone();
        let law = build(&job)?;
        Ok(LawStep { law, job })
    })
}

/// The [`Step`] of a [`Law`]: the controller's role, the reference, the checks.
struct LawStep<L> {
    law: L,
    job: Job,
}

impl<L: Law> Step for LawStep<L> {
    type In = EstimateMsg;
    type Out = CommandMsg;
    const WHO: u32 = who::CONTROLLER;
    const USER_ARGS: bool = true;

    fn role(&self) -> Role {
        Role::Controller {
            slot: self.job.slot,
            standby: self.job.takeover_tick.is_some(),
        }
    }

    fn take_over(&mut self, k: u64, last_seen: Option<&CommandMsg>) -> Result<(), Fault> {
        self.law.take_over(k, last_seen)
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
        let cmd = self.law.step(&e.estimate(), &r)?;
        out.set(&cmd);
        if !out.is_finite() {
            return Err(Fault::internal(format!(
                "the command of tick {k} is not finite: u = {:?}",
                cmd.u
            )));
        }
        out.state = match self.law.snapshot() {
            Some(s) => s,
            None => handover_state(&cmd, &self.job.params),
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job_text(extra: &str) -> String {
        let params = serde_json::to_string(&QuadParams::default()).expect("params");
        format!(
            r#"{{"kind": "nsmc", "dt_s": 0.001, "params": {params},
               "reference": {{"kind": "hold", "pos": [0.0, 0.0, 1.0]}}{extra}}}"#
        )
    }

    #[test]
    fn a_job_reads_its_typed_fields_and_keeps_the_rest() {
        let job = Job::from_json(&job_text(r#", "slot": 1, "takeover_tick": 1500"#)).expect("job");
        assert_eq!(job.dt_s, 0.001);
        assert_eq!(job.params, QuadParams::default());
        assert_eq!((job.slot, job.takeover_tick), (1, Some(1500)));
        assert_eq!(job.reference.eval(3.0).pos, [0.0, 0.0, 1.0]);
        assert_eq!(job.raw["kind"], "nsmc");
        let plain = Job::from_json(&job_text("")).expect("job");
        assert_eq!((plain.slot, plain.takeover_tick), (0, None));
        #[derive(Deserialize)]
        struct Kind {
            kind: String,
        }
        assert_eq!(plain.parse::<Kind>().expect("kind").kind, "nsmc");
    }

    #[test]
    fn a_bad_job_is_refused_with_its_field_named() {
        let e = Job::from_json("{").expect_err("not JSON");
        assert!(matches!(e, JobError::Parse(_)), "{e:?}");
        let e = Job::from_json(r#"{"dt_s": 0.001}"#).expect_err("no params");
        assert!(e.to_string().contains("params"), "{e}");
        let e = Job::from_json(&job_text("").replace("0.001", "-1.0")).expect_err("dt");
        assert!(
            matches!(&e, JobError::Invalid(c) if c.field == "dt_s"),
            "{e:?}"
        );
        let bad = job_text("").replace(r#""pos": [0.0, 0.0, 1.0]"#, r#""pos": [0.0]"#);
        assert!(Job::from_json(&bad).is_err());
    }

    #[test]
    fn the_default_handover_is_the_command_and_its_rotor_speed() {
        let p = QuadParams::default();
        let cmd = Command {
            u: [0.01, -0.02, 0.001, 2.5],
            ..Command::default()
        };
        let w = handover_state(&cmd, &p);
        assert_eq!(w[0..4], cmd.u);
        assert_eq!(w[4], quad_common::mixing::residual_omega(cmd.u, &p));
        assert!(w[4] != 0.0 && w[5..].iter().all(|x| *x == 0.0));
    }
}
