//! The plant process: on tick `k`, integrate the previous tick's command
//! (`x_{k-1} -> x_k`, paper eq 5), measure, publish the measurement and the
//! truth. A thin shell over the `plant` library; see `quad_common::stage`
//! for the protocol.

use std::process::ExitCode;
use std::time::Duration;

use plant::job::PlantJob;
use plant::Plant;
use quad_common::stage::{self, Stage, StageError};
#[allow(unused_imports)]
use quad_common::tick_time;
use quad_common::wire::{
    self, error_code, flags, stage as who, CommandMsg, Header, MeasurementMsg, TickMsg,
};

/// How long the command of the previous tick may lag behind the next tick
/// (it is normally queued before the tick is even sent).
const COMMAND_WAIT: Duration = Duration::from_secs(2);

fn main() -> ExitCode {
    stage::main("plant", run)
}

fn run(st: &Stage) -> Result<(), StageError> {
    let job: PlantJob = stage::read_job().map_err(StageError::Other)?;
    job.plant
        .validate()
        .map_err(|e| StageError::Other(e.within("plant").to_string()))?;
    let mut plant = Plant::new(&job.plant, job.seed, job.dt_s);
    if let Some(s) = &job.resume {
        plant.restore(s);
    }
    let ticks = st.node.inbox::<TickMsg>()?;
    let commands = st.node.inbox_polled::<CommandMsg>()?;
    let out = st.outbox::<MeasurementMsg>()?;
    loop {
        let tick = st.recv(&ticks)?;
        let recv_ns = wire::monotonic_ns();
        let k = tick.header.tick;
        let mut msg = MeasurementMsg {
            header: Header::answering(&tick.header, who::PLANT),
            ..Default::default()
        };
        msg.header.recv_ns = recv_ns;
        if tick.header.is_stop() || tick.kind == wire::tick_kind::STOP {
            msg.header.flags = flags::STOP;
            out.send(msg)?;
            return Ok(());
        }
        // Bring the plant to tick k with the commands of the ticks before it.
        while plant.ticks() < k {
            let want = plant.ticks();
            let cmd = match st.recv_within(&commands, COMMAND_WAIT)? {
                Some(c) => c,
                None => {
                    return fail(
                        &out,
                        msg,
                        error_code::INTERNAL,
                        format!("no command for tick {want} within {COMMAND_WAIT:?}"),
                    )
                }
            };
            if cmd.header.tick < want {
                continue; // a command of an earlier tick (e.g. of a controller being swapped out)
            }
            if cmd.header.tick > want {
                return fail(
                    &out,
                    msg,
                    error_code::INTERNAL,
                    format!(
                        "expected the command of tick {want}, got tick {}",
                        cmd.header.tick
                    ),
                );
            }
            if cmd.header.is_error() {
                // The controller failed: the orchestrator sees that on the command itself.
                return Err(StageError::Other(format!(
                    "controller reported an error at tick {want}; stopping"
                )));
            }
            if !quad_common::all_finite(&cmd.u) {
                return fail(
                    &out,
                    msg,
                    error_code::MALFORMED,
                    format!("command of tick {want} has non-finite inputs {:?}", cmd.u),
                );
            }
            if let Err(e) = plant.advance(cmd.u) {
                msg.set(&plant.state(), &Default::default());
                return fail(&out, msg, error_code::DIVERGED, format!("at tick {k}: {e}"));
            }
        }
        if plant.ticks() != k {
            return fail(
                &out,
                msg,
                error_code::INTERNAL,
                format!("tick {k} is behind the plant (at tick {})", plant.ticks()),
            );
        }
        let truth = plant.state();
        let m = plant.measure();
        msg.set(&truth, &m);
        msg.noise_pos = plant::job::noise_to_wire(&plant.snapshot().noise);
        msg.header.compute_ns = stage::since(recv_ns);
        out.send(msg)?;
    }
}

/// Publish `msg` flagged with an error of `code`, then end the stage with `what`.
fn fail(
    out: &quad_common::transport::Outbox<MeasurementMsg>,
    mut msg: MeasurementMsg,
    code: u32,
    what: String,
) -> Result<(), StageError> {
    msg.header.set_error(who::PLANT, code);
    let _ = out.send(msg);
    Err(StageError::Other(what))
}
