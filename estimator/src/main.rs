//! The estimator process: on measurement `k`, propagate with the command of
//! tick `k - 1`, correct with the measurement (paper eq 6-8), publish the
//! estimate. Bit-identical to the in-process order (correct, control,
//! propagate) because the same operations run on the same values. A thin
//! shell over the `estimator` library; see `quad_common::stage`.

use std::process::ExitCode;
use std::time::Duration;

use estimator::job::EstimatorJob;
use estimator::Estimator;
use quad_common::stage::{self, Stage, StageError};
use quad_common::transport::Outbox;
use quad_common::wire::{
    self, error_code, stage as who, CommandMsg, EstimateMsg, Header, MeasurementMsg,
};

/// How long the previous tick's command may lag behind the next measurement.
const COMMAND_WAIT: Duration = Duration::from_secs(2);

fn main() -> ExitCode {
    stage::main("estimator", run)
}

fn run(st: &Stage) -> Result<(), StageError> {
    let job: EstimatorJob = stage::read_job().map_err(StageError::Other)?;
    job.estimator
        .validate()
        .map_err(|e| StageError::Other(e.within("estimator").to_string()))?;
    let mut est = Estimator::new(job.kind, &job.estimator, &job.params, job.dt_s);
    // Whether the state holds a correction that still has to be propagated.
    let mut pending = false;
    if let Some(s) = job.resume {
        est.restore(s);
        pending = true;
    }
    let meas_in = st.node.inbox::<MeasurementMsg>()?;
    let cmd_in = st.node.inbox_polled::<CommandMsg>()?;
    let out = st.outbox::<EstimateMsg>()?;
    loop {
        let m = st.recv(&meas_in)?;
        let recv_ns = wire::monotonic_ns();
        let k = m.header.tick;
        let mut msg = EstimateMsg {
            header: Header::answering(&m.header, who::ESTIMATOR),
            ..Default::default()
        };
        msg.header.recv_ns = recv_ns;
        if m.header.is_stop() || m.header.is_error() {
            msg.header.forward_flags(&m.header);
            out.send(msg)?;
            return if m.header.is_error() {
                Err(StageError::Other(format!(
                    "upstream error at tick {k}; stopping"
                )))
            } else {
                Ok(())
            };
        }
        if !m.is_finite() {
            return fail(
                &out,
                msg,
                format!("measurement of tick {k} has non-finite values"),
            );
        }
        if pending {
            // The command of tick k - 1 was published before tick k started.
            let want = k.wrapping_sub(1);
            let cmd = loop {
                match st.recv_within(&cmd_in, COMMAND_WAIT)? {
                    Some(c) if c.header.tick < want => continue,
                    Some(c) if c.header.tick == want => break c,
                    Some(c) => {
                        return fail(
                            &out,
                            msg,
                            format!(
                                "expected the command of tick {want}, got tick {}",
                                c.header.tick
                            ),
                        )
                    }
                    None => {
                        return fail(
                            &out,
                            msg,
                            format!("no command for tick {want} within {COMMAND_WAIT:?}"),
                        )
                    }
                }
            };
            if !quad_common::all_finite(&cmd.u) {
                return fail(
                    &out,
                    msg,
                    format!("command of tick {want} has non-finite inputs"),
                );
            }
            est.propagate(cmd.u);
        }
        let e = est.correct(&m.measurement());
        pending = true;
        msg.set(&e);
        msg.state = estimator::job::state_to_wire(&est.snapshot());
        msg.header.compute_ns = stage::since(recv_ns);
        out.send(msg)?;
    }
}

fn fail(out: &Outbox<EstimateMsg>, mut msg: EstimateMsg, what: String) -> Result<(), StageError> {
    msg.header.set_error(who::ESTIMATOR, error_code::MALFORMED);
    let _ = out.send(msg);
    Err(StageError::Other(what))
}
