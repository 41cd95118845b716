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
    job.control.validate().map_err(|e| StageError::Other(e.within("control").to_string()))?;
    let mut ctl = Controller::new(job.kind, &job.control, &job.params, job.dt_s);
    if let Some(s) = job.resume {
        ctl.restore(s);
    }
    let run_id = st.args.run_id;
    let est_in = st.node.inbox::<EstimateMsg>()?;
    let out = st.outbox::<CommandMsg>()?;
    loop {
        let e = st.recv(&est_in)?;
        let recv_ns = wire::monotonic_ns();
        let k = e.header.tick;
        let mut msg = CommandMsg { header: Header::new(who::CONTROLLER, run_id, k, e.header.sim_time_s), ..Default::default() };
        msg.header.recv_ns = recv_ns;
        if e.header.is_stop() || e.header.is_error() {
            msg.header.forward_flags(&e.header);
            out.send(msg)?;
            return if e.header.is_error() { Err(StageError::Other(format!("upstream error at tick {k}; stopping"))) } else { Ok(()) };
        }
        if !e.is_finite() {
            msg.header.set_error(who::CONTROLLER, error_code::MALFORMED);
            let _ = out.send(msg);
            return Err(StageError::Other(format!("estimate of tick {k} has non-finite values")));
        }
        let r = job.reference.eval(quad_common::tick_time(k, job.dt_s));
        let c = ctl.step(&e.estimate(), &r);
        msg.set(&c);
        msg.header.compute_ns = stage::since(recv_ns);
        out.send(msg)?;
    }
}
