//! Finding the stage programs, and spawning each stage with its job.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use quad_controller::job::ControllerJob;
use quad_estimator::job::EstimatorJob;
use quad_plant::job::PlantJob;
use quad_wire::stage::StageArgs;
use quad_wire::wire::{CommandMsg, EstimateMsg, MeasurementMsg};

use super::children::{describe, Children};
use super::error::{PipelineError, SetupError, StartError};
use super::ports::Ports;
use quad_flight::config::FlightConfig;

/// The programs to start for the three stages.
#[derive(Debug, Clone)]
pub struct StageCommands {
    /// The plant's program.
    pub plant: PathBuf,
    /// The estimator's program.
    pub estimator: PathBuf,
    /// Program and arguments of the controller process.
    pub controller: (PathBuf, Vec<String>),
    /// Hot swap to an external controller: its program and arguments.
    pub swap_to: Option<(PathBuf, Vec<String>)>,
}

/// Find the stage binaries (and the external controller, if any). Refused
/// before anything starts when one is missing.
pub fn stage_commands(cfg: &FlightConfig) -> Result<StageCommands, SetupError> {
    let dir = match &cfg.pipeline.stage_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .map_err(SetupError::OwnExe)?
            .parent()
            .map(Path::to_path_buf)
            .ok_or(SetupError::NoExeFolder)?,
    };
    let find = |name: &str| -> Result<PathBuf, SetupError> {
        let path = dir.join(name);
        if is_executable(&path) {
            Ok(path)
        } else {
            Err(SetupError::StageBinary { path })
        }
    };
    let controller = match &cfg.pipeline.controller_cmd {
        Some(c) => external(c, "--controller-cmd")?,
        None => (find("controller")?, Vec::new()),
    };
    let swap_to = match cfg.swap.as_ref().and_then(|s| s.to_cmd.as_deref()) {
        Some(c) => Some(external(c, "--to-cmd")?),
        None => None,
    };
    Ok(StageCommands {
        plant: find("plant")?,
        estimator: find("estimator")?,
        controller,
        swap_to,
    })
}

/// An external program and its arguments, split at whitespace; a bare name is looked up on `PATH`.
fn external(c: &str, option: &'static str) -> Result<(PathBuf, Vec<String>), SetupError> {
    let mut parts = c.split_whitespace().map(String::from);
    let prog = parts.next().ok_or(SetupError::EmptyCommand { option })?;
    let p = PathBuf::from(&prog);
    let path = if p.components().count() > 1 {
        p
    } else {
        which(&prog).unwrap_or(p)
    };
    if !is_executable(&path) {
        return Err(SetupError::External { option, path });
    }
    Ok((path, parts.collect()))
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

fn which(prog: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(prog))
            .find(|p| is_executable(p))
    })
}

/// Refuse a placement that names a core this machine does not have.
pub fn check_placement(cfg: &FlightConfig) -> Result<(), SetupError> {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(0) as usize;
    if let Some(c) = cfg.pipeline.placement.fixed().and_then(|p| p.max_core()) {
        if c >= n {
            return Err(SetupError::NoSuchCore { core: c, cores: n });
        }
    }
    Ok(())
}

/// What the orchestrator keeps of the last completed tick: everything a
/// restarted chain needs to resume exactly there.
#[derive(Clone, Copy)]
pub(super) struct Last {
    pub(super) meas: MeasurementMsg,
    pub(super) est: EstimateMsg,
    pub(super) cmd: CommandMsg,
}

/// The controller process currently flying, and the one waiting to take over.
#[derive(Clone, Copy)]
pub(super) struct ControllerPlan {
    pub(super) kind: quad_controller::ControllerKind,
    pub(super) slot: u32,
    /// Run the hot-swap target program (`StageCommands::swap_to`) instead of the controller.
    pub(super) external: bool,
}

/// Spawns stage processes with their jobs.
pub(super) struct Spawner<'a> {
    pub(super) cfg: &'a FlightConfig,
    pub(super) cmds: &'a StageCommands,
    pub(super) run_id: u64,
}

impl Spawner<'_> {
    fn args(&self, i: usize) -> StageArgs {
        let p = &self.cfg.pipeline;
        let waits = p.wait.0;
        // Stage i's output is received by stage i + 1 (the controller's by the
        // orchestrator): it must notify unless that receiver spins.
        StageArgs {
            run_id: self.run_id,
            wait: waits[i],
            core: p.placement.cores()[i],
            notify: waits[(i + 1) % 4].needs_notify(),
            rt_priority: p.rt_priority,
            mlock: p.mlock(),
            event: self.cfg.wake_event().0,
        }
    }

    fn json<T: serde::Serialize>(v: &T) -> Result<String, PipelineError> {
        serde_json::to_string(v).map_err(|e| PipelineError::Start(StartError::Encode(e)))
    }

    pub(super) fn plant(
        &self,
        children: &mut Children,
        last: Option<&Last>,
    ) -> Result<(), PipelineError> {
        let c = self.cfg;
        let resume = last.map(|l| {
            quad_plant::job::snapshot_from_wire(
                &l.meas.truth,
                &l.meas.noise_pos,
                l.meas.header.tick,
                c.dt_s,
            )
        });
        let job = Self::json(&PlantJob {
            seed: c.seed,
            dt_s: c.dt_s,
            plant: c.plant,
            resume,
        })?;
        children
            .spawn("plant", &self.cmds.plant, &[], &self.args(1), &job)
            .map_err(PipelineError::Start)
    }

    pub(super) fn estimator(
        &self,
        children: &mut Children,
        last: Option<&Last>,
    ) -> Result<(), PipelineError> {
        let c = self.cfg;
        let resume = last.map(|l| quad_estimator::job::state_from_wire(&l.est.state));
        let job = Self::json(&EstimatorJob {
            kind: c.observer_kind(),
            dt_s: c.dt_s,
            params: c.plant.params,
            estimator: c.estimator,
            resume,
        })?;
        children
            .spawn("estimator", &self.cmds.estimator, &[], &self.args(2), &job)
            .map_err(PipelineError::Start)
    }

    pub(super) fn controller(
        &self,
        children: &mut Children,
        plan: ControllerPlan,
        last: Option<&Last>,
        takeover_tick: Option<u64>,
    ) -> Result<(), PipelineError> {
        let c = self.cfg;
        let resume = last.map(|l| quad_controller::job::state_from_wire(&l.cmd.state));
        let job = Self::json(&ControllerJob {
            kind: plan.kind,
            dt_s: c.dt_s,
            params: c.plant.params,
            control: c.control,
            reference: c.reference.clone(),
            resume,
            slot: plan.slot,
            takeover_tick,
        })?;
        let name = if takeover_tick.is_some() {
            "controller (stand-by)"
        } else {
            "controller"
        };
        let (prog, extra) = match (&self.cmds.swap_to, plan.external) {
            (Some((p, a)), true) => (p, a),
            _ => (&self.cmds.controller.0, &self.cmds.controller.1),
        };
        children
            .spawn(name, prog, extra, &self.args(3), &job)
            .map_err(PipelineError::Start)
    }
}

/// Wait until `missing()` reports every port connected. On failure the
/// stages are stopped here, while the run's services still exist: a stage
/// that is still opening its ports then ends by the termination request
/// (silently), instead of failing on services removed under it and
/// printing errors of its own beside the one that matters.
pub(super) fn wait_connected(
    ports: &Ports,
    children: &mut Children,
    timeout: Duration,
    missing: &dyn Fn(&Ports) -> Option<&'static str>,
) -> Result<(), PipelineError> {
    let r = connect(ports, children, timeout, missing);
    if matches!(r, Err(PipelineError::Start(_))) {
        children.stop(Duration::ZERO);
    }
    r
}

/// [`wait_connected`]'s wait.
fn connect(
    ports: &Ports,
    children: &mut Children,
    timeout: Duration,
    missing: &dyn Fn(&Ports) -> Option<&'static str>,
) -> Result<(), PipelineError> {
    let until = Instant::now() + timeout;
    while let Some(m) = missing(ports) {
        if let Some((name, st)) = children.exited() {
            // A stage of another protocol version refuses our `--protocol` at once.
            if let Some(theirs) = st.code().and_then(quad_wire::stage::protocol_of_exit) {
                return Err(StartError::Protocol {
                    stage: name,
                    theirs,
                    ours: quad_wire::wire::PROTOCOL_VERSION,
                }
                .into());
            }
            return Err(StartError::ExitedAtStart {
                stage: name,
                status: describe(&st),
            }
            .into());
        }
        if Instant::now() >= until {
            return Err(StartError::NotConnected {
                stage: m,
                ms: timeout.as_millis(),
            }
            .into());
        }
        if ports.interrupted() {
            return Err(PipelineError::Interrupted { tick: 0 });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}
