//! Helpers for the end-to-end tests: find (and if needed build) the
//! workspace binaries, make unique output folders, run commands with a
//! time limit, and look for leftovers of a run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The target folder holding the binaries of the profile these tests were built with.
pub fn bin_dir() -> PathBuf {
    // current_exe: target/<profile>/deps/<test>-<hash>
    let exe = std::env::current_exe().expect("test executable path");
    let deps = exe.parent().expect("deps folder");
    deps.parent().expect("profile folder").to_path_buf()
}

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// The binaries the end-to-end tests run.
pub const BINARIES: [&str; 6] = [
    "orchestrator",
    "plant",
    "estimator",
    "controller",
    "pd-controller",
    "rogue-controller",
];

/// Newest modification time of the workspace's sources (`*.rs`, `Cargo.toml`, `Cargo.lock`).
fn newest_source(dir: &Path, newest: &mut std::time::SystemTime) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if name != "target" && !name.starts_with('.') {
                newest_source(&p, newest);
            }
        } else if name.ends_with(".rs") || name == "Cargo.toml" || name == "Cargo.lock" {
            if let Ok(t) = e.metadata().and_then(|m| m.modified()) {
                *newest = (*newest).max(t);
            }
        }
    }
}

/// Modification time of `p`, if it exists.
fn modified(p: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// Build the workspace binaries once per test process, in the profile of
/// the tests — unless every one of them is newer than every source file, or
/// a build that started after the last source change succeeded (its stamp
/// file, `e2e-bins.stamp`: cargo leaves up-to-date binaries untouched, and
/// a change to a test file alone does not rebuild them), so that parallel
/// tests (one process each under nextest) do not each start cargo.
pub fn ensure_built() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let mut newest = std::time::SystemTime::UNIX_EPOCH;
        newest_source(&workspace_root(), &mut newest);
        let stamp = bin_dir().join("e2e-bins.stamp");
        let all_there = BINARIES.iter().all(|b| bin_dir().join(b).exists());
        let fresh = BINARIES
            .iter()
            .all(|b| modified(&bin_dir().join(b)).is_some_and(|t| t > newest))
            || (all_there && modified(&stamp).is_some_and(|t| t > newest));
        if fresh {
            return;
        }
        let started = std::time::SystemTime::now();
        let profile = bin_dir()
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        c.current_dir(workspace_root())
            .args(["build", "--workspace", "--bins", "--quiet"]);
        if profile == "release" {
            c.arg("--release");
        }
        let st = c.status().expect("run cargo build");
        assert!(st.success(), "cargo build of the workspace binaries failed");
        // The stamp carries the time the build started: a source changed
        // during the build is newer, and the next test builds again.
        if let Ok(f) = std::fs::File::create(&stamp) {
            let _ = f.set_modified(started);
        }
    });
}

/// Path of a workspace binary (built if needed).
pub fn bin(name: &str) -> PathBuf {
    ensure_built();
    let p = bin_dir().join(name);
    assert!(p.exists(), "binary {} not found", p.display());
    p
}

/// A test's output folder: removed when the test ends well, kept (and its
/// path printed) when it panics, so a failure leaves its evidence and a green
/// suite leaves nothing under the target folder.
#[derive(Debug)]
pub struct OutDir(PathBuf);

impl std::ops::Deref for OutDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for OutDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for OutDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("test outputs kept in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh, unique folder under the target folder for one test's outputs
/// (see [`OutDir`]: gone when the test passes).
pub fn out_dir(tag: &str) -> OutDir {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let p = bin_dir()
        .join("e2e-out")
        .join(format!("{tag}-{}-{n}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&p).expect("create test output folder");
    OutDir(p)
}

/// Run `cmd`, killing it after `limit`; returns its output.
pub fn run_with_limit(mut cmd: Command, limit: Duration) -> Output {
    cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("spawn");
    let start = Instant::now();
    loop {
        match child.try_wait().expect("wait") {
            Some(_) => break,
            None if start.elapsed() > limit => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("output");
                panic!(
                    "command timed out after {limit:?}\nstdout:\n{}\nstderr:\n{}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            None => std::thread::sleep(Duration::from_millis(10)),
        }
    }
    child.wait_with_output().expect("output")
}

/// `orchestrator` with arguments, run to completion within `limit`.
pub fn orchestrator(args: &[&str], limit: Duration) -> Output {
    let mut c = Command::new(bin("orchestrator"));
    c.args(args);
    run_with_limit(c, limit)
}

/// Standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Standard output as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub use quad_wire::host::processes_mentioning;

/// What iceoryx2 still holds of a run (services, nodes, files in /dev/shm and /tmp/iceoryx2).
pub fn leftovers(run_id_hex: &str) -> Vec<String> {
    match u64::from_str_radix(run_id_hex, 16) {
        Ok(id) => quad_wire::transport::leftovers(id),
        Err(_) => vec![format!("bad run id {run_id_hex}")],
    }
}

/// Parse a JSON file.
pub fn read_json(p: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("read {}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", p.display()))
}

// ---------------------------------------------------------------------------
// Fault-injection helpers: a launched orchestrator that is always cleaned up,
// its stage processes, signals, and checks of a written trajectory.

/// Send `sig` to `pid` (a process this test found itself). Returns whether kill(2) succeeded.
pub fn signal(pid: u32, sig: i32) -> bool {
    // SAFETY: kill(2) has no memory-safety preconditions.
    unsafe { libc::kill(pid as i32, sig) == 0 }
}

/// `(state, ppid)` of a process from `/proc/<pid>/stat`; `None` if it is gone.
pub fn proc_stat(pid: u32) -> Option<(char, u32)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name is in parentheses and may contain spaces: parse after the last ')'.
    let rest = &s[s.rfind(')')? + 1..];
    let mut it = rest.split_whitespace();
    let state = it.next()?.chars().next()?;
    let ppid = it.next()?.parse().ok()?;
    Some((state, ppid))
}

/// Whether `pid` still runs (a zombie counts as gone: it has exited).
pub fn alive(pid: u32) -> bool {
    matches!(proc_stat(pid), Some((s, _)) if s != 'Z' && s != 'X')
}

fn cmdline(pid: u32) -> Option<Vec<String>> {
    let c = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    Some(
        c.split(|b| *b == 0)
            .filter(|p| !p.is_empty())
            .map(|p| String::from_utf8_lossy(p).into_owned())
            .collect(),
    )
}

/// A stage process: pid, program name (basename of `argv[0]`) and run id (from `--run-id`).
#[derive(Debug, Clone, PartialEq)]
pub struct StageProc {
    pub pid: u32,
    pub name: String,
    pub run_id: String,
}

/// The live child processes of `parent` (scan of /proc/*/stat for ppid == parent).
pub fn stage_children(parent: u32) -> Vec<StageProc> {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Some((state, ppid)) = proc_stat(pid) else {
                continue;
            };
            if ppid != parent || state == 'Z' {
                continue;
            }
            let Some(args) = cmdline(pid) else { continue };
            let name = args
                .first()
                .map(|a| a.rsplit('/').next().unwrap_or(a).to_string())
                .unwrap_or_default();
            let run_id = args
                .iter()
                .position(|a| a == "--run-id")
                .and_then(|i| args.get(i + 1))
                .cloned()
                .unwrap_or_default();
            if run_id.is_empty() {
                continue; // forked, not yet exec'd (or not a stage)
            }
            v.push(StageProc { pid, name, run_id });
        }
    }
    v.sort_by_key(|p| p.pid);
    v
}

/// Live processes (not zombies) whose command line carries `run_id` (the run's stages).
pub fn run_processes(run_id: &str) -> Vec<(u32, String)> {
    processes_mentioning(run_id)
        .into_iter()
        .filter(|(pid, _)| alive(*pid))
        .collect()
}

/// Poll `cond` every millisecond until it holds or `limit` passes; returns the time it took, if it held.
pub fn wait_for(limit: Duration, mut cond: impl FnMut() -> bool) -> Option<Duration> {
    let start = Instant::now();
    loop {
        if cond() {
            return Some(start.elapsed());
        }
        if start.elapsed() > limit {
            return None;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// An `orchestrator` process started by a test, with stdout and stderr in
/// files of its output folder. Dropping it kills the orchestrator and every
/// process of its run (found by parent pid and by run id), so nothing a
/// test started outlives the test, even when an assertion fails.
pub struct Launched {
    pub child: std::process::Child,
    pub out: PathBuf,
    /// Run id (hex), once known from a stage's command line.
    pub run_id: Option<String>,
    /// Every stage pid seen so far.
    pub seen: Vec<StageProc>,
    status: Option<std::process::ExitStatus>,
}

impl Launched {
    /// Start `orchestrator <sub> --out <out> <args>` with extra environment variables.
    pub fn start(sub: &str, out: &Path, args: &[&str], envs: &[(&str, &str)]) -> Self {
        Self::start_with_out(sub, out, out, args, envs)
    }

    /// Like [`Launched::start`] with `--out out_arg`, logging into `logs` (e.g. for an unwritable `--out`).
    pub fn start_with_out(
        sub: &str,
        logs: &Path,
        out_arg: &Path,
        args: &[&str],
        envs: &[(&str, &str)],
    ) -> Self {
        let out = logs;
        let mut c = Command::new(bin("orchestrator"));
        c.arg(sub).arg("--out").arg(out_arg).args(args);
        for (k, v) in envs {
            c.env(k, v);
        }
        let so = std::fs::File::create(out.join("orchestrator.stdout")).expect("stdout file");
        let se = std::fs::File::create(out.join("orchestrator.stderr")).expect("stderr file");
        c.stdin(Stdio::null()).stdout(so).stderr(se);
        let child = c.spawn().expect("spawn orchestrator");
        Launched {
            child,
            out: out.to_path_buf(),
            run_id: None,
            seen: Vec::new(),
            status: None,
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The orchestrator's live stage processes now (and remember them).
    pub fn stages(&mut self) -> Vec<StageProc> {
        let v = stage_children(self.pid());
        for p in &v {
            if self.run_id.is_none() && !p.run_id.is_empty() {
                self.run_id = Some(p.run_id.clone());
            }
            if !self.seen.iter().any(|s| s.pid == p.pid) {
                self.seen.push(p.clone());
            }
        }
        v
    }

    /// Wait until at least `n` stages run; panics after `limit`.
    pub fn wait_stages(&mut self, n: usize, limit: Duration) -> Vec<StageProc> {
        let start = Instant::now();
        loop {
            let v = self.stages();
            if v.len() >= n {
                return v;
            }
            if let Some(st) = self.try_wait() {
                panic!(
                    "orchestrator exited ({st:?}) before {n} stages ran; stderr:\n{}",
                    self.stderr()
                );
            }
            assert!(
                start.elapsed() < limit,
                "{n} stages did not start within {limit:?} (saw {v:?})"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Wait until the orchestrator reports that the stages are connected and
    /// the ticks flow (its `stages connected` line on stderr).
    pub fn wait_flying(&mut self, limit: Duration) {
        let start = Instant::now();
        while !self.stderr().contains("stages connected") {
            if let Some(st) = self.try_wait() {
                panic!(
                    "orchestrator exited ({st:?}) before flying; stderr:\n{}",
                    self.stderr()
                );
            }
            assert!(
                start.elapsed() < limit,
                "not flying within {limit:?}; stderr:\n{}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The live stage named `name` (basename of its program).
    pub fn stage(&mut self, name: &str) -> StageProc {
        self.stages()
            .into_iter()
            .find(|p| p.name == name)
            .unwrap_or_else(|| panic!("no live `{name}` stage"))
    }

    pub fn try_wait(&mut self) -> Option<std::process::ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().expect("try_wait");
        }
        self.status
    }

    /// Wait for the orchestrator to exit; `None` if it still runs after `limit`.
    pub fn wait_exit(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.try_wait() {
                return Some(s);
            }
            if start.elapsed() > limit {
                return None;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(self.out.join("orchestrator.stderr")).unwrap_or_default()
    }

    pub fn stdout(&self) -> String {
        std::fs::read_to_string(self.out.join("orchestrator.stdout")).unwrap_or_default()
    }

    /// Kill whatever of this run still runs: the orchestrator, its children, the run's processes.
    pub fn kill_all(&mut self) {
        if self.try_wait().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        let mut pids: Vec<u32> = stage_children(self.pid())
            .into_iter()
            .map(|p| p.pid)
            .collect();
        if let Some(id) = &self.run_id {
            pids.extend(run_processes(id).into_iter().map(|(p, _)| p));
        }
        for s in &self.seen {
            // Only if it is still the same process (the run id on its command line).
            if cmdline(s.pid).is_some_and(|a| a.contains(&s.run_id)) {
                pids.push(s.pid);
            }
        }
        pids.sort_unstable();
        pids.dedup();
        for p in pids {
            signal(p, libc::SIGKILL);
        }
    }
}

impl Drop for Launched {
    fn drop(&mut self) {
        self.kill_all();
    }
}

/// The `tick` column of a trajectory.csv, after checking that every row is
/// complete (as many fields as the header, each a number) and the file ends
/// with a newline.
pub fn trajectory_ticks(p: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("read {}: {e}", p.display()));
    assert!(text.ends_with('\n'), "{}: last row is cut off", p.display());
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let ti = header
        .iter()
        .position(|h| *h == "tick")
        .expect("tick column");
    let mut ticks = Vec::new();
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(
            f.len(),
            header.len(),
            "{}: row {i} has {} fields, header {}",
            p.display(),
            f.len(),
            header.len()
        );
        for v in &f {
            assert!(
                v.parse::<f64>().is_ok(),
                "{}: row {i}: `{v}` is not a number",
                p.display()
            );
        }
        ticks.push(
            f[ti]
                .parse()
                .unwrap_or_else(|_| panic!("row {i}: tick `{}`", f[ti])),
        );
    }
    ticks
}

/// Assert the trajectory's ticks are exactly 0, 1, ..., n-1; returns n.
pub fn assert_continuous(p: &Path) -> u64 {
    let t = trajectory_ticks(p);
    for (i, k) in t.iter().enumerate() {
        assert_eq!(
            *k,
            i as u64,
            "{}: row {i} has tick {k} (gap or repeat)",
            p.display()
        );
    }
    t.len() as u64
}

/// Compare two trajectory.csv files byte for byte; on a difference, say
/// which line, column and values differ first.
pub fn assert_same_trajectory(a: &Path, b: &Path) {
    let x = std::fs::read_to_string(a.join("trajectory.csv")).expect("csv a");
    let y = std::fs::read_to_string(b.join("trajectory.csv")).expect("csv b");
    assert!(!x.is_empty(), "{} is empty", a.display());
    if x == y {
        return;
    }
    let header: Vec<&str> = x.lines().next().unwrap_or("").split(',').collect();
    let (lx, ly): (Vec<&str>, Vec<&str>) = (x.lines().collect(), y.lines().collect());
    for (i, (p, q)) in lx.iter().zip(ly.iter()).enumerate() {
        if p != q {
            let (fp, fq): (Vec<&str>, Vec<&str>) = (p.split(',').collect(), q.split(',').collect());
            let diffs: Vec<String> = fp
                .iter()
                .zip(fq.iter())
                .enumerate()
                .filter(|(_, (u, v))| u != v)
                .take(6)
                .map(|(j, (u, v))| format!("{}: {u} vs {v}", header.get(j).unwrap_or(&"?")))
                .collect();
            panic!(
                "trajectories differ first at line {i} (row tick {}): {diffs:?}\n  {}\n  {}",
                fp[0],
                a.display(),
                b.display()
            );
        }
    }
    panic!(
        "trajectories differ in length: {} vs {} lines ({} vs {})",
        lx.len(),
        ly.len(),
        a.display(),
        b.display()
    );
}

/// A folder of fake `plant` / `estimator` / `controller` executables that
/// only create `<dir>/marker-<name>` when run (proof that a stage was started).
pub fn fake_stage_dir(tag: &str, leave_out: Option<&str>) -> OutDir {
    use std::os::unix::fs::PermissionsExt;
    let d = out_dir(tag);
    for n in ["plant", "estimator", "controller"] {
        if Some(n) == leave_out {
            continue;
        }
        let p = d.join(n);
        std::fs::write(
            &p,
            format!("#!/bin/sh\ntouch '{}/marker-{n}'\nexit 0\n", d.display()),
        )
        .expect("write fake stage");
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    }
    d
}

/// The marker files of a [`fake_stage_dir`] (stages that were started).
pub fn markers(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("marker-"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

pub mod python;
pub mod serial;
