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

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// Build the workspace binaries once per test process, in the profile of the tests.
pub fn ensure_built() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let profile = bin_dir().file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        c.current_dir(workspace_root()).args(["build", "--workspace", "--bins", "--quiet"]);
        if profile == "release" {
            c.arg("--release");
        }
        let st = c.status().expect("run cargo build");
        assert!(st.success(), "cargo build of the workspace binaries failed");
    });
}

/// Path of a workspace binary (built if needed).
pub fn bin(name: &str) -> PathBuf {
    ensure_built();
    let p = bin_dir().join(name);
    assert!(p.exists(), "binary {} not found", p.display());
    p
}

/// A fresh, unique folder under the target folder for one test's outputs.
pub fn out_dir(tag: &str) -> PathBuf {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let p = bin_dir().join("e2e-out").join(format!("{tag}-{}-{n}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&p).expect("create test output folder");
    p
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

/// Processes whose command line mentions `needle` (e.g. a run id), other than this one.
pub fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let me = std::process::id();
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
            if pid == me {
                continue;
            }
            if let Ok(c) = std::fs::read(e.path().join("cmdline")) {
                let cmd = String::from_utf8_lossy(&c).replace('\0', " ");
                if cmd.contains(needle) {
                    v.push((pid, cmd));
                }
            }
        }
    }
    v
}

/// What iceoryx2 still holds of a run (services, nodes, files in /dev/shm and /tmp/iceoryx2).
pub fn leftovers(run_id_hex: &str) -> Vec<String> {
    match u64::from_str_radix(run_id_hex, 16) {
        Ok(id) => quad_common::transport::leftovers(id),
        Err(_) => vec![format!("bad run id {run_id_hex}")],
    }
}

/// Parse a JSON file.
pub fn read_json(p: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("read {}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", p.display()))
}
