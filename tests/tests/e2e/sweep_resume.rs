//! Sweep shards that survive: a sweep SIGKILLed at random points, several
//! times, then resumed, writes the `runs.parquet` (and `summary.md`) of the
//! uninterrupted sweep byte for byte; SIGINT/SIGTERM write what is done and
//! exit 130/143; `sweep-status` and `merge` name the shards not done.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use quad_e2e::{bin, orchestrator, out_dir, run_with_limit, stderr, stdout};

const LIMIT: Duration = Duration::from_secs(600);

/// 1200 runs of scenario A (1 s, 1000 ticks) with two controllers, one
/// drawn parameter: long enough to be killed many times, short to fly.
const SPEC: &str = r#"
runs = 1200
seed = 11
scenarios = ["A"]
set = { duration_s = 1.0 }
[[controllers]]
controller = "nsmc"
observer = "smo"
[[controllers]]
controller = "pid"
observer = "gyro"
[[params]]
name = "mass"
key = "plant.mismatch.mass"
dist = "uniform"
low = 0.8
high = 1.2
"#;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

fn sweep_cmd(spec: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(bin("orchestrator"));
    c.args([
        "sweep",
        s(spec),
        "--out",
        s(out),
        "--no-plots",
        "--jobs",
        "2",
    ])
    .args(extra);
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "JOB_COMPLETION_INDEX",
        "HQ_TASK_ID",
        "AWS_BATCH_JOB_ARRAY_INDEX",
    ] {
        c.env_remove(k);
    }
    c
}

fn ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed ({:?}): {}\n{}",
        o.status,
        stderr(o),
        stdout(o)
    );
}

/// Whole part files in `dir/parts` (none when the folder is gone).
fn parts(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("parts"))
        .map(|rd| {
            rd.flatten()
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.starts_with("part-") && n.ends_with(".parquet")
                })
                .count()
        })
        .unwrap_or(0)
}

/// A small xorshift, seeded from the clock (printed on failure).
struct Rng(u64);
impl Rng {
    fn next(&mut self, below: u64) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0 % below.max(1)
    }
}

fn spawn(mut c: Command) -> Child {
    c.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn sweep")
}

/// Wait until `dir` has more than `before` parts (or the child ended), then
/// `extra_ms` more; true when the child is still running then.
fn wait_for_parts(child: &mut Child, dir: &Path, before: usize, extra_ms: u64) -> bool {
    let t0 = Instant::now();
    while parts(dir) <= before && t0.elapsed() < LIMIT {
        if child.try_wait().expect("try_wait").is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(extra_ms));
    child.try_wait().expect("try_wait").is_none()
}

#[test]
fn a_sweep_sigkilled_at_random_points_and_resumed_writes_the_uninterrupted_bytes() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-kill-resume");
    let spec = out.join("spec.toml");
    std::fs::write(&spec, SPEC).expect("spec");
    let whole = out.join("whole");
    ok(
        &run_with_limit(sweep_cmd(&spec, &whole, &[]), LIMIT),
        "uninterrupted sweep",
    );
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64 | 1)
        .unwrap_or(1);
    let mut rng = Rng(seed);
    let killed = out.join("killed");
    let mut kills = Vec::new();
    for round in 0..6 {
        let mut child = spawn(sweep_cmd(
            &spec,
            &killed,
            &["--resume", "--flush-every", "0.05"],
        ));
        // Round 0: anywhere in the first 150 ms (start-up included); then
        // after 1-3 more parts, at a random moment after a flush.
        let alive = if round == 0 {
            std::thread::sleep(Duration::from_millis(rng.next(150)));
            child.try_wait().expect("try_wait").is_none()
        } else {
            let before = parts(&killed) + rng.next(3) as usize;
            wait_for_parts(&mut child, &killed, before, rng.next(60))
        };
        if !alive {
            let o = child.wait_with_output().expect("output");
            ok(&o, "a sweep that ended before its kill");
            break;
        }
        child.kill().expect("SIGKILL");
        let o = child.wait_with_output().expect("output");
        assert_eq!(
            std::os::unix::process::ExitStatusExt::signal(&o.status),
            Some(libc::SIGKILL),
            "seed {seed}: {}",
            stderr(&o)
        );
        kills.push(parts(&killed));
    }
    assert!(
        kills.len() >= 3,
        "seed {seed}: the sweep was killed only {} times before it ended: {kills:?}",
        kills.len()
    );
    let o = run_with_limit(sweep_cmd(&spec, &killed, &["--resume"]), LIMIT);
    ok(&o, "the last --resume");
    assert!(
        stderr(&o).contains("runs on disk") || kills.iter().all(|&k| k == 0),
        "seed {seed}: resumed from the parts: {}",
        stderr(&o)
    );
    for f in ["runs.parquet", "summary.md", "sweep.json"] {
        let a = std::fs::read(whole.join(f)).expect("whole");
        let b = std::fs::read(killed.join(f)).expect("resumed");
        assert!(
            a == b,
            "seed {seed}, kills with parts on disk {kills:?}: {f} differs"
        );
    }
    assert!(!killed.join("parts").exists(), "parts/ removed at the end");
}

/// SIGTERM and SIGINT: the finished runs on disk, exit 143 / 130;
/// `sweep-status` says partial; a sweep without --resume refuses the
/// folder; `--resume` finishes with the uninterrupted bytes.
#[test]
fn sigterm_and_sigint_write_what_is_done_and_exit_143_and_130() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-signals");
    let spec = out.join("spec.toml");
    std::fs::write(&spec, SPEC).expect("spec");
    let whole = out.join("whole");
    ok(
        &run_with_limit(sweep_cmd(&spec, &whole, &[]), LIMIT),
        "uninterrupted sweep",
    );
    for (sig, code) in [(libc::SIGTERM, 143), (libc::SIGINT, 130)] {
        let dir = out.join(format!("sig{sig}"));
        let mut child = spawn(sweep_cmd(&spec, &dir, &["--flush-every", "0.05"]));
        assert!(
            wait_for_parts(&mut child, &dir, 1, 0),
            "still flying after two parts"
        );
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(child.id() as i32, sig) };
        let o = child.wait_with_output().expect("output");
        assert_eq!(o.status.code(), Some(code), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("--resume") && parts(&dir) >= 2,
            "{}",
            stderr(&o)
        );
        let st = orchestrator(&["sweep-status", s(&dir)], LIMIT);
        assert_eq!(st.status.code(), Some(1), "{}", stderr(&st));
        assert!(
            stdout(&st).contains("shard 0/1: partial (") && stdout(&st).contains("of 1200 runs"),
            "{}",
            stdout(&st)
        );
        let again = run_with_limit(sweep_cmd(&spec, &dir, &[]), LIMIT);
        assert_eq!(again.status.code(), Some(2), "{}", stderr(&again));
        assert!(
            stderr(&again).contains("add --resume"),
            "{}",
            stderr(&again)
        );
        ok(
            &run_with_limit(sweep_cmd(&spec, &dir, &["--resume"]), LIMIT),
            "resume",
        );
        assert!(
            std::fs::read(dir.join("runs.parquet")).expect("resumed")
                == std::fs::read(whole.join("runs.parquet")).expect("whole"),
            "signal {sig}: resumed runs.parquet is the uninterrupted one"
        );
    }
}

/// A sweep folder with a shard done, one partial and one missing:
/// `sweep-status` lists them, `merge` refuses naming both (non-zero),
/// `merge --wait` names the missing one once it has waited, shards of
/// another sweep id are refused by `merge --sweep-id`, and of another spec
/// by `merge --spec`.
#[test]
fn sweep_status_and_merge_name_the_partial_and_missing_shards() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-status");
    let spec = out.join("spec.toml");
    std::fs::write(&spec, SPEC.replace("runs = 1200", "runs = 9")).expect("spec");
    let res = out.join("res");
    let shard = |i: u32, id: &str| -> PathBuf {
        let o = run_with_limit(
            sweep_cmd(
                &spec,
                &res,
                &["--shard", &format!("{i}/3"), "--sweep-id", id],
            ),
            LIMIT,
        );
        ok(&o, "shard");
        res.join(format!("shard-{i:04}-of-0003"))
    };
    shard(0, "one");
    let partial = shard(1, "one");
    // Shard 1 as a task killed after its first part: its parts, no sweep.json.
    std::fs::create_dir_all(partial.join("parts")).expect("parts");
    std::fs::rename(
        partial.join("runs.parquet"),
        partial.join("parts/part-000000.parquet"),
    )
    .expect("part");
    std::fs::rename(partial.join("sweep.json"), partial.join("parts/info.json")).expect("info");
    let st = orchestrator(&["sweep-status", s(&res)], LIMIT);
    assert_eq!(st.status.code(), Some(1), "{}", stderr(&st));
    let text = stdout(&st);
    assert!(
        text.contains("shard 0/3: done")
            && text.contains("shard 1/3: partial (3 of 3 runs on disk)")
            && text.contains("shard 2/3: missing"),
        "{text}"
    );
    let merged = out.join("merged");
    let o = orchestrator(
        &["merge", s(&res), "--out", s(&merged), "--no-plots"],
        LIMIT,
    );
    assert_ne!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not done: 1 (partial), 2 (missing)"),
        "{}",
        stderr(&o)
    );
    assert!(!merged.exists(), "nothing written");
    // Finish shard 1 by resuming, and fly shard 2 under another sweep id.
    ok(
        &run_with_limit(
            sweep_cmd(
                &spec,
                &res,
                &["--shard", "1/3", "--sweep-id", "one", "--resume"],
            ),
            LIMIT,
        ),
        "resume shard 1",
    );
    // Shard 2 not flown yet: `merge --wait` waits a little, then names it.
    let o = orchestrator(
        &[
            "merge",
            s(&res),
            "--out",
            s(&merged),
            "--no-plots",
            "--wait",
            "0.5",
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not done: 2 (missing)"),
        "{}",
        stderr(&o)
    );
    assert!(!merged.exists(), "nothing written");
    shard(2, "two");
    let o = orchestrator(
        &[
            "merge",
            s(&res),
            "--out",
            s(&merged),
            "--no-plots",
            "--sweep-id",
            "one",
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("shard-0002-of-0003") && stderr(&o).contains("\"two\""),
        "{}",
        stderr(&o)
    );
    shard(2, "one");
    let o = orchestrator(&["sweep-status", s(&res)], LIMIT);
    ok(&o, "all done");
    // `--spec`: the shards' spec hash must be that spec's (with its --runs).
    let other = out.join("other");
    let o = orchestrator(
        &[
            "merge",
            s(&res),
            "--out",
            s(&other),
            "--no-plots",
            "--spec",
            s(&spec),
            "--runs",
            "10",
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("shards of another spec") && !other.exists(),
        "{}",
        stderr(&o)
    );
    ok(
        &orchestrator(
            &[
                "merge",
                s(&res),
                "--out",
                s(&merged),
                "--no-plots",
                "--sweep-id",
                "one",
                "--spec",
                s(&spec),
                "--wait",
                "60",
            ],
            LIMIT,
        ),
        "merge",
    );
}

/// A sweep SIGKILLed after it made `parts/` but before its description
/// was renamed in place (only `parts/.info.json.tmp` there; seen at a
/// random kill point): `--resume` starts afresh and writes the
/// uninterrupted bytes.
#[test]
fn a_sweep_killed_before_its_description_was_in_place_resumes() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-resume-early-kill");
    let spec = out.join("spec.toml");
    std::fs::write(&spec, SPEC.replace("runs = 1200", "runs = 9")).expect("spec");
    let whole = out.join("whole");
    ok(
        &run_with_limit(sweep_cmd(&spec, &whole, &[]), LIMIT),
        "uninterrupted sweep",
    );
    let killed = out.join("killed");
    std::fs::create_dir_all(killed.join("parts")).expect("parts");
    std::fs::write(killed.join("parts/.info.json.tmp"), "{\"spec_ha").expect("tmp");
    ok(
        &run_with_limit(sweep_cmd(&spec, &killed, &["--resume"]), LIMIT),
        "--resume",
    );
    assert!(
        std::fs::read(killed.join("runs.parquet")).expect("resumed")
            == std::fs::read(whole.join("runs.parquet")).expect("whole"),
        "resumed runs.parquet is the uninterrupted one"
    );
}
