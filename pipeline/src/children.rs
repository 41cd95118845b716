//! The stage processes of a run: spawned with their job on stdin, watched,
//! stopped, and always reaped: dropping [`Children`] kills whatever still runs.

use std::io::Write;
use std::os::fd::AsFd;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use quad_wire::stage::StageArgs;

use super::error::StartError;

/// Resident set size of one process at the start and at the end of the run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Memory {
    /// The process (`orchestrator`, `plant`, ...).
    pub process: &'static str,
    /// After the first ticks ([`crate::MEMORY_SAMPLE_TICK`]) \[kB].
    pub rss_kb_start: u64,
    /// At the end of the run \[kB].
    pub rss_kb_end: u64,
}

/// VmRSS of a process \[kB] from /proc.
pub(super) fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// The stage processes; dropping this kills and reaps whatever still runs,
/// so no stage outlives the orchestrator's run, whatever happens.
pub(super) struct Children {
    procs: Vec<(&'static str, Child)>,
    exits: Vec<(&'static str, Option<ExitStatus>)>,
    /// Processes expected to exit by themselves (a swapped-out controller).
    retiring: Vec<(&'static str, Child)>,
}

impl Children {
    pub(super) fn new() -> Self {
        Children {
            procs: Vec::new(),
            exits: Vec::new(),
            retiring: Vec::new(),
        }
    }

    /// How each stage process ended, in the order they ended.
    pub(super) fn take_exits(&mut self) -> Vec<(&'static str, Option<ExitStatus>)> {
        std::mem::take(&mut self.exits)
    }

    pub(super) fn spawn(
        &mut self,
        name: &'static str,
        prog: &Path,
        extra: &[String],
        args: &StageArgs,
        job: &str,
    ) -> Result<(), StartError> {
        // A stage's standard output (a user's `print()` in a Python
        // controller, say) goes to the orchestrator's standard error: seen on
        // the terminal, and never mixed into the report on standard output.
        let stdout = std::io::stderr()
            .as_fd()
            .try_clone_to_owned()
            .map_err(|source| StartError::Spawn {
                stage: name,
                prog: prog.to_path_buf(),
                source,
            })?;
        let mut c = Command::new(prog);
        c.args(extra)
            .args(args.to_args())
            .stdin(Stdio::piped())
            .stdout(Stdio::from(stdout))
            .stderr(Stdio::inherit());
        let mut child = c.spawn().map_err(|source| StartError::Spawn {
            stage: name,
            prog: prog.to_path_buf(),
            source,
        })?;
        let mut stdin = child
            .stdin
            .take()
            .ok_or(StartError::NoStdin { stage: name })?;
        let r = stdin.write_all(job.as_bytes());
        drop(stdin);
        self.procs.push((name, child));
        match r {
            // The stage closed its stdin before reading the job: it is exiting
            // (e.g. it refused our `--protocol`). Its exit status says why, and
            // the connection wait reports it (see `wait_connected`).
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            r => r.map_err(|source| StartError::Job {
                stage: name,
                source,
            }),
        }
    }

    /// Rename the process `from` to `to` (the stand-by controller becomes the controller).
    pub(super) fn rename(&mut self, from: &str, to: &'static str) {
        for (name, _) in &mut self.procs {
            if *name == from {
                *name = to;
            }
        }
    }

    /// `(name, pid)` of the running stages, the orchestrator first.
    pub(super) fn pids(&self) -> Vec<(&'static str, u32)> {
        let mut v = vec![("orchestrator", std::process::id())];
        v.extend(self.procs.iter().map(|(n, c)| (*n, c.id())));
        v
    }

    /// Expect the process `name` to exit by itself from now on.
    pub(super) fn retire(&mut self, name: &str) {
        if let Some(i) = self.procs.iter().position(|(n, _)| *n == name) {
            let p = self.procs.remove(i);
            self.retiring.push(p);
        }
    }

    /// The first stage that has exited, with its status.
    pub(super) fn exited(&mut self) -> Option<(&'static str, ExitStatus)> {
        for (name, c) in &mut self.procs {
            if let Ok(Some(st)) = c.try_wait() {
                return Some((name, st));
            }
        }
        None
    }

    /// Wait up to `grace` for every stage to exit; then SIGTERM, then SIGKILL.
    pub(super) fn stop(&mut self, grace: Duration) {
        let until = Instant::now() + grace;
        self.reap_until(until);
        for (_, c) in &self.procs {
            // SAFETY: kill(2) on our own child's pid.
            unsafe {
                libc::kill(c.id() as i32, libc::SIGTERM);
                // A stopped stage (SIGSTOP, a debugger) handles SIGTERM only once continued.
                libc::kill(c.id() as i32, libc::SIGCONT);
            }
        }
        self.reap_until(Instant::now() + Duration::from_millis(500));
        for (_, c) in &mut self.procs {
            let _ = c.kill();
        }
        self.reap_until(Instant::now() + Duration::from_secs(5));
    }

    pub(super) fn reap_until(&mut self, until: Instant) {
        self.procs.append(&mut self.retiring);
        while !self.procs.is_empty() {
            let mut i = 0;
            while i < self.procs.len() {
                match self.procs[i].1.try_wait() {
                    Ok(Some(st)) => {
                        let (name, _) = self.procs.remove(i);
                        self.exits.push((name, Some(st)));
                    }
                    Ok(None) => i += 1,
                    Err(_) => {
                        let (name, _) = self.procs.remove(i);
                        self.exits.push((name, None));
                    }
                }
            }
            if self.procs.is_empty() || Instant::now() >= until {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in self.procs.iter_mut().chain(self.retiring.iter_mut()) {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub(super) fn describe(st: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (st.code(), st.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(9)) => "was killed (SIGKILL)".into(),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".into(),
    }
}
