//! `orchestrator sweep` and `merge`: sharded and merged equals unsharded,
//! the scheduler variables pick the shard, the replay command of
//! `summary.md` reproduces its row's metrics exactly, `runs.parquet` reads
//! in pyarrow, bad specs and mismatched shards are refused with exit 2.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use quad_e2e::python::run_script;
use quad_e2e::{bin, orchestrator, out_dir, run_with_limit, stderr, stdout};

const LIMIT: Duration = Duration::from_secs(600);

/// A small sweep: 8 runs of 0.3 s, two controllers, on scenario A; the
/// `inertia` choice of 0.001 makes the PID diverge within a few ticks.
const SPEC: &str = r#"
runs = 8
seed = 5
scenarios = ["A"]
set = { duration_s = 0.3 }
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
[[params]]
name = "disturbance"
key = "plant.noise.disturbance_std"
relative = true
dist = "normal"
mean = 1.0
std = 0.5
min = 0.2
max = 3.0
[[params]]
name = "inertia"
keys = ["plant.mismatch.ix", "plant.mismatch.iy", "plant.mismatch.thrust_factor"]
dist = "choice"
values = [1.0, 0.001]
"#;

fn write_spec(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write spec");
    p
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

fn sweep(spec: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = Command::new(bin("orchestrator"));
    c.args(["sweep", s(spec), "--out", s(out), "--no-plots"])
        .args(extra);
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "JOB_COMPLETION_INDEX",
        "HQ_TASK_ID",
        "AWS_BATCH_JOB_ARRAY_INDEX",
        "AWS_BATCH_JOB_ARRAY_SIZE",
    ] {
        c.env_remove(k);
    }
    c.envs(env.iter().copied());
    run_with_limit(c, LIMIT)
}

fn ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed: {}\n{}",
        stderr(o),
        stdout(o)
    );
}

/// The `run` column of a runs.parquet, read by pyarrow.
fn runs_of(p: &Path) -> Vec<u64> {
    let o = run_script(
        "import sys, pyarrow.parquet as pq; print(' '.join(str(r) for r in pq.read_table(sys.argv[1]).column('run').to_pylist()))",
        &[s(p)],
    );
    assert!(o.status.success(), "pyarrow: {}", stderr(&o));
    stdout(&o)
        .split_whitespace()
        .map(|w| w.parse().expect("run index"))
        .collect()
}

#[test]
fn sweep_sharded_four_ways_and_merged_equals_the_unsharded_sweep() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-merge");
    let spec = write_spec(&out, "spec.toml", SPEC);
    let whole = out.join("whole");
    let o = sweep(&spec, &whole, &[], &[]);
    ok(&o, "unsharded sweep");
    assert!(
        stdout(&o).contains("flights/s"),
        "throughput printed: {}",
        stdout(&o)
    );
    let shards = out.join("shards");
    for i in 0..4 {
        ok(
            &sweep(&spec, &shards, &["--shard", &format!("{i}/4")], &[]),
            "shard",
        );
    }
    let merged = out.join("merged");
    let o = orchestrator(
        &["merge", s(&shards), "--out", s(&merged), "--no-plots"],
        LIMIT,
    );
    ok(&o, "merge");
    let a = std::fs::read(whole.join("runs.parquet")).expect("whole");
    let b = std::fs::read(merged.join("runs.parquet")).expect("merged");
    let o = run_script(
        "import sys, pyarrow.parquet as pq\na = pq.read_table(sys.argv[1]); b = pq.read_table(sys.argv[2])\nassert a.num_rows == 16, a.num_rows\nassert a.equals(b), 'rows differ'\nprint('same')",
        &[s(&whole.join("runs.parquet")), s(&merged.join("runs.parquet"))],
    );
    assert!(
        o.status.success() && stdout(&o).contains("same"),
        "pyarrow: {}",
        stderr(&o)
    );
    assert!(
        a == b,
        "merged runs.parquet is byte for byte the unsharded one"
    );
    assert_eq!(
        std::fs::read_to_string(whole.join("summary.md")).expect("summary"),
        std::fs::read_to_string(merged.join("summary.md")).expect("summary"),
    );
    // Order: by run index, then controller.
    assert_eq!(
        runs_of(&merged.join("runs.parquet")),
        (0..8).flat_map(|r| [r, r]).collect::<Vec<u64>>()
    );
}

#[test]
fn runs_parquet_reads_in_pyarrow_with_draws_metrics_and_failures() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-pyarrow");
    let spec = write_spec(&out, "spec.toml", SPEC);
    ok(&sweep(&spec, &out.join("r"), &[], &[]), "sweep");
    let script = r#"
import sys, pyarrow.parquet as pq
f = pq.ParquetFile(sys.argv[1])
meta = f.metadata.metadata
assert b'quadpipe.spec_hash' in meta and b'quadpipe.version' in meta, meta
t = f.read()
assert t.num_rows == 16
names = t.column_names
for c in ['run', 'scenario', 'controller_name', 'controller', 'observer', 'seed', 'mass', 'disturbance', 'inertia', 'failed', 'fail_tick', 'fail_time_s', 'phi_settling_time_s', 'phi_rms_error', 'settling_time_s', 'pos_rms_error_m', 'chattering_u1_u2_per_s', 'success', 'replay']:
    assert c in names, c
rows = t.to_pylist()
assert set(r['controller_name'] for r in rows) == {'nsmc-smo', 'pid-gyro'}
assert all(0.8 <= r['mass'] < 1.2 for r in rows)
# every controller flies the same draws
for r in range(8):
    a, b = [x for x in rows if x['run'] == r]
    assert (a['seed'], a['mass'], a['disturbance'], a['inertia']) == (b['seed'], b['mass'], b['disturbance'], b['inertia'])
failed = [r for r in rows if r['failed']]
assert failed, 'the 0.001 inertia makes the PID diverge'
for r in failed:
    assert r['fail_tick'] is not None and r['fail_time_s'] > 0 and r['fail_reason'] and not r['success']
    assert r['inertia'] == 0.001
print(len(failed))
"#;
    let o = run_script(script, &[s(&out.join("r").join("runs.parquet"))]);
    assert!(
        o.status.success(),
        "pyarrow checks: {}{}",
        stderr(&o),
        stdout(&o)
    );
}

#[test]
fn the_replay_command_of_summary_md_reproduces_the_metrics_exactly() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-replay");
    let spec = write_spec(&out, "spec.toml", SPEC);
    let r = out.join("r");
    ok(&sweep(&spec, &r, &[], &[]), "sweep");
    let md = std::fs::read_to_string(r.join("summary.md")).expect("summary.md");
    let cmds: Vec<&str> = md
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("orchestrator sim "))
        .collect();
    assert_eq!(cmds.len(), 2, "one worst run per controller:\n{md}");
    for (i, cmd) in cmds.iter().enumerate() {
        let dir = out.join(format!("replay-{i}"));
        let line = format!(
            "{} {} --out {}",
            bin("orchestrator").display(),
            cmd.strip_prefix("orchestrator ").expect("prefix"),
            dir.display()
        );
        let mut c = Command::new("sh");
        c.args(["-c", &line]);
        let o = run_with_limit(c, LIMIT);
        let script = r#"
import sys, json, pyarrow.parquet as pq
rows = [x for x in pq.read_table(sys.argv[1]).to_pylist() if x['replay'] == sys.argv[3]]
assert len(rows) == 1, len(rows)
row = rows[0]
doc = json.load(open(sys.argv[2]))
m = doc['metrics']
if row['failed']:
    assert doc['error'] and doc['ticks_completed'] < doc['ticks_planned'], doc['error']
for ch in ['phi', 'theta', 'psi', 'z', 'x', 'y']:
    for key in m[ch]:
        a, b = row[ch + '_' + key], m[ch][key]
        assert a == b, (ch, key, a, b)
assert row['chattering_u1_u2_per_s'] == m['chattering_u1_u2_per_s']
assert [row['chattering_u%d_per_s' % k] for k in range(1, 5)] == m['chattering_per_s']
assert row['seed'] == doc['seed']
assert (row['controller'], row['observer']) == (doc['controller'], doc['observer'])
assert doc['config']['plant']['mismatch']['mass'] == row['mass']
print('failed' if row['failed'] else 'flown')
"#;
        let v = run_script(
            script,
            &[
                s(&r.join("runs.parquet")),
                s(&dir.join("metrics.json")),
                cmd,
            ],
        );
        assert!(
            v.status.success(),
            "replay {cmd}\nsim: {}\ncheck: {}{}",
            stderr(&o),
            stderr(&v),
            stdout(&v)
        );
        let failed = stdout(&v).contains("failed");
        assert_eq!(
            o.status.code(),
            Some(if failed { 1 } else { 0 }),
            "sim exit: {}",
            stderr(&o)
        );
    }
}

/// Environment, extra flags, expected shard index and count, source named on stderr.
type SchedCase<'a> = (&'a [(&'a str, &'a str)], &'a [&'a str], u64, u64, &'a str);

#[test]
fn each_scheduler_variable_picks_its_shard() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-sched");
    let spec = write_spec(&out, "spec.toml", SPEC);
    let cases: &[SchedCase] = &[
        (
            &[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
            ],
            &[],
            2,
            3,
            "Slurm",
        ),
        (
            &[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_MIN", "4"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
            ],
            &[],
            1,
            3,
            "Slurm",
        ),
        (
            &[("JOB_COMPLETION_INDEX", "1")],
            &["--shards", "4"],
            1,
            4,
            "Kubernetes",
        ),
        (
            &[("HQ_TASK_ID", "3")],
            &["--shards", "4"],
            3,
            4,
            "HyperQueue",
        ),
        (
            &[
                ("AWS_BATCH_JOB_ARRAY_INDEX", "0"),
                ("AWS_BATCH_JOB_ARRAY_SIZE", "2"),
            ],
            &[],
            0,
            2,
            "AWS Batch",
        ),
        // --shard wins over the variables.
        (
            &[
                ("SLURM_ARRAY_TASK_ID", "0"),
                ("SLURM_ARRAY_TASK_COUNT", "2"),
            ],
            &["--shard", "1/3"],
            1,
            3,
            "--shard",
        ),
    ];
    for (k, (env, extra, i, n, source)) in cases.iter().enumerate() {
        let dir = out.join(format!("case-{k}"));
        let o = sweep(&spec, &dir, extra, env);
        ok(&o, source);
        assert!(
            stderr(&o).contains(&format!("shard {i}/{n} from {source}")),
            "{source}: {}",
            stderr(&o)
        );
        let pq = dir
            .join(format!("shard-{i:04}-of-{n:04}"))
            .join("runs.parquet");
        let want: Vec<u64> = (0..8)
            .filter(|r| r % n == *i)
            .flat_map(|r| [r, r])
            .collect();
        assert_eq!(runs_of(&pq), want, "{source}");
    }
    // An index without a count is refused, naming what is missing.
    let o = sweep(
        &spec,
        &out.join("bad"),
        &[],
        &[("JOB_COMPLETION_INDEX", "1")],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--shards"), "{}", stderr(&o));
}

#[test]
fn bad_specs_and_mismatched_shards_are_refused_with_exit_2() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-bad");
    // (replaced text, replacement, what the one-line message must name)
    let cases: [(&str, &str, &[&str]); 10] = [
        ("low = 0.8", "low = 1.5", &["params[0].high"]),
        ("dist = \"uniform\"", "dist = \"beta\"", &["params[0].dist"]),
        (
            "controller = \"pid\"",
            "controller = \"lqr\"",
            &["controllers[1].controller"],
        ),
        ("runs = 8", "runs = -1", &["runs"]),
        (
            "key = \"plant.mismatch.mass\"",
            "key = \"plant.mismatch.massx\"",
            &["massx"],
        ),
        ("seed = 5", "seed = 5\nrunz = 1", &["runz"]),
        // A field of another distribution, a mean outside the
        // clip range, a bad key in a controller's `set`.
        (
            "low = 0.8",
            "low = 0.8\nmin = 0.5",
            &["`params[0].min` is not a field of a `uniform` parameter"],
        ),
        (
            "values = [1.0, 0.001]",
            "values = [1.0, 0.001]\nstd = 0.1",
            &["`params[2].std` is not a field of a `choice` parameter"],
        ),
        (
            "mean = 1.0",
            "mean = 3.5",
            &["`params[1].mean`", "clip range"],
        ),
        (
            "observer = \"smo\"",
            "observer = \"smo\"\nset = { \"estimator.smo.innr\" = \"linear\" }",
            &["`controllers[0].set`", "estimator.smo.innr"],
        ),
    ];
    for (k, (from, to, names)) in cases.iter().enumerate() {
        assert!(SPEC.contains(from), "{from}");
        let spec = write_spec(&out, &format!("bad-{k}.toml"), &SPEC.replacen(from, to, 1));
        let o = sweep(&spec, &out.join(format!("bad-{k}")), &[], &[]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{to}: {e}");
        let lines: Vec<&str> = e
            .lines()
            .filter(|l| !l.starts_with("sweep: shard"))
            .collect();
        assert!(
            lines.len() == 1
                && lines[0].starts_with("error: ")
                && names.iter().all(|n| e.contains(n)),
            "{to}: one line naming {names:?}: {e}"
        );
    }
    // Shards of two different specs, and an incomplete set, are refused.
    let a = write_spec(&out, "a.toml", SPEC);
    let b = write_spec(&out, "b.toml", &SPEC.replace("seed = 5", "seed = 6"));
    ok(
        &sweep(&a, &out.join("sa"), &["--shard", "0/2"], &[]),
        "shard a",
    );
    ok(
        &sweep(&b, &out.join("sb"), &["--shard", "1/2"], &[]),
        "shard b",
    );
    let o = orchestrator(
        &[
            "merge",
            s(&out.join("sa")),
            s(&out.join("sb")),
            "--out",
            s(&out.join("m")),
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("spec hash"), "{}", stderr(&o));
    let o = orchestrator(
        &["merge", s(&out.join("sa")), "--out", s(&out.join("m"))],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not done: 1 (missing)"),
        "{}",
        stderr(&o)
    );
}

/// `--jobs 0` (no worker thread) is refused while parsing the arguments,
/// exit 2 naming the flag, before any flight; `--jobs 1` flies.
#[test]
fn jobs_0_is_refused_with_exit_2() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-jobs");
    let spec = write_spec(&out, "spec.toml", &SPEC.replace("runs = 8", "runs = 1"));
    let o = sweep(&spec, &out.join("j0"), &["--jobs", "0"], &[]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("--jobs"), "names the flag: {e}");
    assert!(!out.join("j0").exists(), "nothing written");
    ok(
        &sweep(&spec, &out.join("j1"), &["--jobs", "1"], &[]),
        "--jobs 1",
    );
    assert!(out.join("j1/runs.parquet").exists());
}

/// `deploy/slurm/sweep.sbatch` with a stand-in `sbatch` that records its
/// arguments: the submitter asks for the array and a merge job after it
/// (`afterany`); the array tasks of a stepped array (`--array=0-4:2`, run
/// here one after another with the variables Slurm sets) and the merge
/// job's command give the unsharded sweep's rows. (CI also submits it to a
/// real one-node Slurm: `.ci/run`.)
#[test]
fn the_slurm_script_submits_an_array_and_a_dependent_merge_that_works() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-slurm");
    let spec = write_spec(&out, "spec.toml", SPEC);
    let fake = out.join("bin");
    std::fs::create_dir_all(&fake).expect("bin dir");
    let log = out.join("sbatch.log");
    let sbatch = fake.join("sbatch");
    std::fs::write(
        &sbatch,
        format!(
            "#!/bin/sh\nn=$(grep -c '^call' {log} 2>/dev/null || echo 0)\necho call >> {log}\nfor a in \"$@\"; do printf '%s\\n' \"$a\" >> {log}; done\necho $((100 + n))\n",
            log = log.display()
        ),
    )
    .expect("fake sbatch");
    Command::new("chmod")
        .args(["+x", s(&sbatch)])
        .status()
        .expect("chmod");
    let script = quad_e2e::workspace_root().join("deploy/slurm/sweep.sbatch");
    let res = out.join("res");
    let path = format!(
        "{}:{}",
        fake.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let orch = bin("orchestrator");
    let run = |env: &[(&str, &str)]| {
        let mut c = Command::new("bash");
        c.args([s(&script), s(&spec), s(&res)])
            .env("PATH", &path)
            .env("ORCHESTRATOR", &orch)
            .env_remove("SLURM_ARRAY_TASK_ID");
        c.envs(env.iter().copied());
        run_with_limit(c, LIMIT)
    };
    let o = run(&[]);
    ok(&o, "submit");
    let text = std::fs::read_to_string(&log).expect("sbatch log");
    let calls: Vec<Vec<&str>> = text
        .split("call\n")
        .filter(|c| !c.is_empty())
        .map(|c| c.lines().collect())
        .collect();
    assert_eq!(calls.len(), 2, "{text}");
    assert!(
        calls[0].contains(&s(&script)) && calls[0].contains(&"--parsable"),
        "{text}"
    );
    assert!(
        calls[1].contains(&"--dependency=afterany:100"),
        "merge after the array: {text}"
    );
    let wrap = calls[1]
        .iter()
        .find_map(|a| a.strip_prefix("--wrap="))
        .expect("--wrap");
    assert!(wrap.contains(" merge "), "{wrap}");
    let sweep_id = stdout(&o)
        .split("sweep id ")
        .nth(1)
        .map(|w| w.trim().to_string())
        .expect("the submitter prints the sweep id");
    for i in [0, 2, 4] {
        let id = i.to_string();
        ok(
            &run(&[
                ("SLURM_ARRAY_TASK_ID", &id),
                ("SLURM_ARRAY_TASK_MIN", "0"),
                ("SLURM_ARRAY_TASK_STEP", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
                ("SLURM_CPUS_PER_TASK", "1"),
                ("SWEEP_ID", &sweep_id),
            ]),
            "array task",
        );
    }
    let mut c = Command::new("sh");
    c.args(["-c", wrap]);
    ok(&run_with_limit(c, LIMIT), "merge job");
    let whole = out.join("whole");
    ok(&sweep(&spec, &whole, &[], &[]), "unsharded");
    assert!(
        std::fs::read(res.join("merged/runs.parquet")).expect("merged")
            == std::fs::read(whole.join("runs.parquet")).expect("whole"),
        "the Slurm merge equals the unsharded sweep"
    );
}

/// `--pipeline` flies each run as real processes (the model error reaches
/// the plant process through its job): the same rows as in process.
#[test]
fn a_pipeline_sweep_writes_the_rows_of_the_in_process_sweep() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("sweep-pipeline");
    let text = SPEC
        .replace("runs = 8", "runs = 2")
        .replace("duration_s = 0.3", "duration_s = 0.2")
        .replace("values = [1.0, 0.001]", "values = [1.0, 0.9]");
    let spec = write_spec(&out, "spec.toml", &text);
    ok(
        &sweep(&spec, &out.join("p"), &["--pipeline"], &[]),
        "pipeline sweep",
    );
    ok(&sweep(&spec, &out.join("s"), &[], &[]), "in-process sweep");
    assert!(
        std::fs::read(out.join("p/runs.parquet")).expect("p")
            == std::fs::read(out.join("s/runs.parquet")).expect("s"),
        "pipeline and in-process rows are the same bytes"
    );
}
