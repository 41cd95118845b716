//! The stage shell (`quad_wire::stage`) seen from outside: a stage of another
//! protocol version is refused at once, a stage killed while it creates
//! its iceoryx2 node leaves nothing that `check-clean` misses or that the
//! clean-up keeps, and launches whose plant is killed during start-up leave
//! no node files once the next launch has run (item 7).

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use quad_e2e::{
    bin, leftovers, out_dir, processes_mentioning, run_with_limit, signal, stderr, Launched,
};
use quad_wire::transport::{self, HalfCreatedNode};
use quad_wire::wire::PROTOCOL_VERSION;

/// Upper bound for any single command of these tests.
const LIMIT: Duration = Duration::from_secs(60);

fn run_id_hex() -> String {
    format!("{:016x}", transport::unique_run_id())
}

#[test]
fn a_stage_refuses_an_orchestrator_of_another_protocol_with_its_version() {
    let _lock = quad_e2e::serial::shared();
    let theirs = PROTOCOL_VERSION + 1;
    let mut c = Command::new(bin("plant"));
    c.args(["--run-id", &run_id_hex(), "--wait", "block"])
        .args(["--protocol", &theirs.to_string()])
        .stdin(Stdio::null());
    let out = run_with_limit(c, LIMIT);
    let err = stderr(&out);
    assert_eq!(
        out.status.code(),
        Some(i32::from(quad_wire::stage::PROTOCOL_EXIT_BASE) + PROTOCOL_VERSION as i32),
        "{err}"
    );
    assert_eq!(
        quad_wire::stage::protocol_of_exit(out.status.code().unwrap_or(0)),
        Some(PROTOCOL_VERSION)
    );
    for v in [PROTOCOL_VERSION, theirs] {
        assert!(err.contains(&format!("v{v}")), "names v{v}: {err}");
    }
}

/// A `--stage-dir` whose plant behaves like a stage built with protocol
/// version `PROTOCOL_VERSION + 1`: it refuses the `--protocol` the
/// orchestrator passes, with the exit code of its version. (Without that
/// argument it would wait for ticks on its own version's services, as a real
/// v2 stage does, and the run would end in a connect timeout.)
fn stage_dir_with_newer_plant(tag: &str) -> quad_e2e::OutDir {
    use std::os::unix::fs::PermissionsExt;
    let d = out_dir(tag);
    let v = PROTOCOL_VERSION + 1;
    let code = u32::from(quad_wire::stage::PROTOCOL_EXIT_BASE) + v;
    let script = format!(
        "#!/bin/sh\n\
         case \" $* \" in\n\
         *\" --protocol {PROTOCOL_VERSION} \"*)\n\
           echo \"plant: error: this stage speaks protocol v{v}, the orchestrator v{PROTOCOL_VERSION}\" >&2\n\
           exit {code};;\n\
         esac\n\
         exec sleep 30\n"
    );
    let p = d.join("plant");
    std::fs::write(&p, script).expect("write the v2 plant");
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    for n in ["estimator", "controller"] {
        std::os::unix::fs::symlink(bin(n), d.join(n)).expect("link a v1 stage");
    }
    d
}

#[test]
fn a_stage_of_another_protocol_is_named_at_once_not_after_the_connect_timeout() {
    let _lock = quad_e2e::serial::shared();
    let dir = stage_dir_with_newer_plant("v2-plant");
    let out = out_dir("v2-plant-out");
    let o = quad_e2e::orchestrator(
        &[
            "launch",
            "--scenario",
            "A",
            "--duration",
            "0.1",
            "--out",
            out.to_str().expect("utf8"),
            "--stage-dir",
            dir.to_str().expect("utf8"),
        ],
        LIMIT,
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let want = format!(
        "plant speaks protocol v{}, this orchestrator v{PROTOCOL_VERSION}",
        PROTOCOL_VERSION + 1
    );
    assert!(err.contains(&want), "expected `{want}` in: {err}");
    assert!(!err.contains("did not connect"), "{err}");
    // The v1 stages that did start are gone, with their resources.
    // A run that fails before its first tick prints the error alone; its id is in latency.json.
    let run = quad_e2e::read_json(&out.join("latency.json"))["run_id"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert_eq!(
        run.len(),
        16,
        "run id in {}",
        out.join("latency.json").display()
    );
    assert!(processes_mentioning(&run).is_empty());
    assert!(leftovers(&run).is_empty(), "{:#?}", leftovers(&run));
}

/// A stage that refuses to start (here the template controller, given an
/// argument it does not take) is the only stage that says so: the others,
/// stopped while they open their ports, end silently, instead of failing on
/// the run's services removed under them ("DoesNotExist ... is the run
/// still going?"). Three launches, since the other stages' timing varies.
#[test]
fn a_stage_refusing_to_start_is_the_only_error_printed() {
    let _lock = quad_e2e::serial::shared();
    let pd = bin("pd-controller");
    let cmd = format!("{} --ki 1", pd.to_str().expect("utf8"));
    for i in 0..3 {
        let out = out_dir(&format!("refusal-{i}"));
        let o = quad_e2e::orchestrator(
            &[
                "launch",
                "--duration",
                "0.5",
                "--controller-cmd",
                &cmd,
                "--out",
                out.to_str().expect("utf8"),
            ],
            LIMIT,
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{err}");
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(
            lines,
            [
                "pd-controller: error: unknown argument `--ki` (this controller takes --kp and --kd)",
                "error: pipeline did not start: controller exited with code 2 during start-up",
            ],
            "{err}"
        );
        let run = quad_e2e::read_json(&out.join("latency.json"))["run_id"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        assert_eq!(run.len(), 16, "run id in latency.json");
        assert!(processes_mentioning(&run).is_empty());
        assert!(leftovers(&run).is_empty(), "{:#?}", leftovers(&run));
    }
}

/// Start `plant` for run `run`, and SIGKILL it as soon as its node folder
/// appears plus `extra` (spinning on the folder listing: the window between
/// folder and monitor is short). Returns the plant's pid.
fn kill_plant_while_it_creates_its_node(run: &str, extra: Duration) -> u32 {
    let mut child = Command::new(bin("plant"))
        .args(["--run-id", run, "--wait", "block"])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn plant");
    let pid = child.id();
    let nodes = transport::node_dir();
    let start = Instant::now();
    let mut seen: Option<Instant> = None;
    while start.elapsed() < Duration::from_secs(5) {
        if seen.is_none() && node_dirs_of(&nodes, pid).next().is_some() {
            seen = Some(Instant::now());
        }
        if seen.is_some_and(|t| t.elapsed() >= extra) {
            break;
        }
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    // Its stdin (the job) is never written: the plant would wait for it.
    let _ = child.stdin.take().map(|mut s| s.flush());
    pid
}

fn node_dirs_of(nodes: &Path, pid: u32) -> impl Iterator<Item = u128> {
    std::fs::read_dir(nodes)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u128>().ok())
        .filter(move |id| (id >> 64) as u32 == pid)
}

fn half_created_of(pid: u32) -> Vec<HalfCreatedNode> {
    transport::half_created_nodes()
        .into_iter()
        .filter(|n| n.pid == pid)
        .collect()
}

#[test]
fn a_stage_killed_while_creating_its_node_is_seen_by_check_clean_and_removed() {
    let _lock = quad_e2e::serial::shared();
    let nodes = transport::node_dir();
    let mut half = 0;
    let mut named = 0;
    for attempt in 0..60u32 {
        let run = run_id_hex();
        // Kill at once when the folder appears, or a few tens of us later.
        let extra = Duration::from_micros(u64::from(attempt % 6) * 20);
        let pid = kill_plant_while_it_creates_its_node(&run, extra);
        let left = half_created_of(pid);
        for n in &left {
            half += 1;
            assert!(!n.owner_alive, "{n:?}");
            if let Some(name) = &n.name {
                assert!(name.contains(&run), "{name} names run {run}");
                // `check-clean RUN` sees it (unless another process's clean-up,
                // e.g. a launch running beside this test, removed it meanwhile).
                let o = quad_e2e::orchestrator(&["check-clean", &run], LIMIT);
                let reported = leftovers(&run);
                if half_created_of(pid).is_empty() {
                    continue;
                }
                named += 1;
                assert_ne!(o.status.code(), Some(0), "check-clean misses {n:?}");
                assert!(
                    reported.iter().any(|l| l.contains("half-created")),
                    "{reported:#?}"
                );
            }
        }
        // The clean-up every launch runs removes it (and any dead node of the plant).
        transport::cleanup_dead_nodes();
        assert!(
            half_created_of(pid).is_empty(),
            "half-created node of {pid} kept"
        );
        assert_eq!(
            node_dirs_of(&nodes, pid).count(),
            0,
            "a node folder of {pid} kept"
        );
        assert!(leftovers(&run).is_empty(), "{:#?}", leftovers(&run));
        if named >= 3 {
            break;
        }
    }
    eprintln!("half-created nodes reproduced: {half} (with a complete details file: {named})");
    assert!(
        half > 0,
        "no kill landed between the node folder and its monitor"
    );
}

/// Node ids in iceoryx2's node folder (folders and monitor files) owned by one of `pids`.
fn node_files_of(pids: &[u32]) -> Vec<String> {
    let owned = |id: u128| pids.contains(&((id >> 64) as u32));
    std::fs::read_dir(transport::node_dir())
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| {
            let id = n
                .split(['_', '.'])
                .find_map(|part| part.parse::<u128>().ok());
            id.is_some_and(owned)
        })
        .collect()
}

/// Start a launch, SIGKILL its plant `after` its node folder appears; returns the pids
/// of the run's processes (orchestrator first) and its run id.
fn launch_and_kill_the_plant(after: Duration) -> (Vec<u32>, String) {
    let out = out_dir("kill-at-start");
    let args = ["--scenario", "A", "--duration", "1"];
    let mut l = Launched::start("launch", &out, &args, &[]);
    let start = Instant::now();
    let plant = loop {
        if let Some(p) = l.stages().into_iter().find(|p| p.name == "plant") {
            break p;
        }
        assert!(l.try_wait().is_none(), "launch ended: {}", l.stderr());
        assert!(start.elapsed() < LIMIT, "no plant within {LIMIT:?}");
    };
    // From its node folder on, it opens the run's services and ports.
    let nodes = transport::node_dir();
    while node_dirs_of(&nodes, plant.pid).next().is_none() && start.elapsed() < LIMIT {
        if l.try_wait().is_some() {
            break;
        }
    }
    std::thread::sleep(after);
    signal(plant.pid, libc::SIGKILL);
    let st = l.wait_exit(LIMIT).expect("the launch ends");
    assert_ne!(st.code(), Some(0), "a run without its plant fails");
    let mut pids = vec![l.pid()];
    pids.extend(l.seen.iter().map(|p| p.pid));
    (pids, plant.run_id)
}

#[test]
fn plants_killed_during_start_up_leave_no_node_files_after_the_next_launch() {
    let _lock = quad_e2e::serial::shared();
    let mut pids = Vec::new();
    let mut runs = Vec::new();
    for ms in 0..8u64 {
        let (p, run) = launch_and_kill_the_plant(Duration::from_millis(ms));
        pids.extend(p);
        runs.push(run);
    }
    eprintln!(
        "[stage_shell] after 8 launches with a killed plant: {} node files of theirs",
        node_files_of(&pids).len()
    );
    let out = out_dir("after-kill-at-start");
    let o = quad_e2e::orchestrator(
        &[
            "launch",
            "--out",
            out.to_str().expect("utf8"),
            "--scenario",
            "A",
            "--duration",
            "0.2",
        ],
        LIMIT,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        node_files_of(&pids),
        Vec::<String>::new(),
        "node files of the killed runs"
    );
    let orphans: Vec<_> = transport::orphan_nodes()
        .into_iter()
        .filter(|n| pids.contains(&n.pid))
        .collect();
    assert!(orphans.is_empty(), "{orphans:#?}");
    for run in &runs {
        assert!(leftovers(run).is_empty(), "{run}: {:#?}", leftovers(run));
    }
    let o = quad_e2e::orchestrator(&["check-clean", "--orphans"], LIMIT);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn check_clean_orphans_removes_a_dead_processs_node_and_keeps_a_live_ones() {
    let _lock = quad_e2e::serial::shared();
    let dead = {
        let mut c = Command::new("true").spawn().expect("true");
        let pid = c.id();
        c.wait().expect("reap");
        pid
    };
    let fake = |pid: u32| {
        let low = u128::from(quad_wire::wire::monotonic_ns()) & u128::from(u64::MAX);
        let dir = transport::node_dir().join(((u128::from(pid) << 64) | low).to_string());
        std::fs::create_dir_all(&dir).expect("node folder");
        std::fs::write(dir.join("iox2_7.service_tag"), b"").expect("tag");
        dir
    };
    let (orphan, live) = (fake(dead), fake(std::process::id()));
    let o = quad_e2e::orchestrator(&["check-clean", "--orphans"], LIMIT);
    let text = quad_e2e::stdout(&o);
    assert_eq!(o.status.code(), Some(0), "{text}{}", stderr(&o));
    assert!(text.contains("no orphan node left"), "{text}");
    assert!(!orphan.exists(), "the dead process's node is removed");
    assert!(live.exists(), "the live process's node is kept");
    std::fs::remove_dir_all(&live).expect("remove the live fake");
}
