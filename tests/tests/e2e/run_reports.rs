//! What a run says of itself: the header names the flight by its config
//! names, a hot swap stands in the header, `latency.md`, `latency.json`
//! and both job summaries (launch's and check-latency's, which also name
//! the run and its folder), the "wrote" line lists `flight.mcap`, the RSS
//! table names the tick it was sampled at, and a signal ends `live` as it
//! ends `launch` and `sweep`: with 128 + signal.

use std::path::Path;
use std::time::{Duration, Instant};

use quad_e2e::{leftovers, out_dir, read_json, run_processes, signal, wait_for, Launched};

/// Upper bound for any single run of these tests.
const LIMIT: Duration = Duration::from_secs(120);
/// A tick deadline a busy machine cannot miss (these tests are not about timing).
const PATIENT: [&str; 2] = ["--tick-timeout-ms", "10000"];

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

/// Run `orchestrator <sub> --out out args` to its end, with `envs`; (exit code, stdout, stderr).
fn run(
    sub: &str,
    out: &Path,
    args: &[&str],
    envs: &[(&str, &str)],
) -> (Option<i32>, String, String) {
    let mut l = Launched::start(sub, out, args, envs);
    let st = l
        .wait_exit(LIMIT)
        .unwrap_or_else(|| panic!("{sub} {args:?} did not finish within {LIMIT:?}"));
    (st.code(), l.stdout(), l.stderr())
}

#[test]
fn a_hot_swap_is_stated_in_the_header_the_reports_and_the_job_summaries() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("swap-stated");
    let summary = out.join("summary.md");
    let flight = [
        "--scenario",
        "B",
        "--duration",
        "3",
        "--swap-controller-at",
        "1.5",
        "--to",
        "pid",
    ];
    let mut args = flight.to_vec();
    args.extend_from_slice(&PATIENT);
    let run_out = out.join("run");
    std::fs::create_dir_all(&run_out).expect("run folder");
    let env = [("GITHUB_STEP_SUMMARY", s(&summary))];
    let (code, stdout, stderr) = run("launch", &run_out, &args, &env);
    assert_eq!(code, Some(0), "{stderr}");
    let line = "hot swap at tick 1500 (1.5 s): nsmc to pid, 0 ticks missed";
    let header: Vec<&str> = stdout.lines().take(2).collect();
    assert!(
        header[0].starts_with("pipeline run ")
            && header[0].ends_with("scenario B controller nsmc observer smo seed 1: 3000 ticks"),
        "the header names the observer by its config name: {header:?}"
    );
    assert_eq!(header[1], line, "{stdout}");
    let md = std::fs::read_to_string(run_out.join("latency.md")).expect("latency.md");
    assert!(md.contains(&format!("- {line}\n")), "{md}");
    let rep = read_json(&run_out.join("latency.json"));
    let h = &rep["hot_swap"];
    assert_eq!(
        (
            h["tick"].as_u64(),
            h["to"].as_str(),
            h["ticks_missed"].as_u64()
        ),
        (Some(1500), Some("pid"), Some(0)),
        "{h}"
    );
    let run_id = rep["run_id"].as_str().expect("run id").to_string();
    let job = std::fs::read_to_string(&summary).expect("launch's job summary");
    assert!(
        job.starts_with(&format!("Pipeline run `{run_id}` (scenario B controller nsmc observer smo seed 1), results in `{}`", run_out.display())),
        "launch's summary names the run and its folder: {job}"
    );
    assert!(job.contains(line), "{job}");
    // check-latency's summary: the run's folder, its id and its swap.
    let budget = out.join("budget.toml");
    std::fs::write(
        &budget,
        "[[budget]]\nhistogram = \"tick.end_to_end\"\npercentile = \"p50\"\nmax_us = 1000000\n",
    )
    .expect("budget");
    let mut c = std::process::Command::new(quad_e2e::bin("orchestrator"));
    c.args(["check-latency", s(&run_out), "--budget", s(&budget)])
        .envs(env);
    let check = quad_e2e::run_with_limit(c, LIMIT);
    assert_eq!(check.status.code(), Some(0), "{}", quad_e2e::stderr(&check));
    let job = std::fs::read_to_string(&summary).expect("job summary");
    let named = format!("- `{}`: run `{run_id}`; {line}", run_out.display());
    assert!(
        job.contains(&named),
        "check-latency's summary names run and folder: {job}"
    );
    assert_gone(&run_id);
    // sim states the swap in its header as well.
    let sim = out.join("sim");
    std::fs::create_dir_all(&sim).expect("sim folder");
    let (code, stdout, stderr) = run("sim", &sim, &flight, &[]);
    assert_eq!(code, Some(0), "{stderr}");
    let header: Vec<&str> = stdout.lines().take(2).collect();
    assert!(
        header[0].starts_with("scenario B controller nsmc observer smo seed 1: 3000 ticks in "),
        "{header:?}"
    );
    assert_eq!(header[1], line);
}

#[test]
fn the_wrote_line_lists_flight_mcap_and_the_rss_table_its_tick() {
    let _lock = quad_e2e::serial::shared();
    let out = out_dir("wrote-line");
    let sim_args = ["--scenario", "A", "--duration", "1"];
    let (code, stdout, stderr) = run("sim", &out, &sim_args, &[]);
    assert_eq!(code, Some(0), "{stderr}");
    let d = out.display();
    assert!(
        stdout.contains(&format!(
            "wrote {d}/trajectory.csv, {d}/flight.mcap and {d}/metrics.json"
        )),
        "{stdout}"
    );
    let mut no_mcap = sim_args.to_vec();
    no_mcap.push("--no-mcap");
    let (code, stdout, _) = run("sim", &out, &no_mcap, &[]);
    assert_eq!(code, Some(0));
    assert!(
        stdout.contains(&format!("wrote {d}/trajectory.csv and {d}/metrics.json")),
        "{stdout}"
    );
    let mut args = sim_args.to_vec();
    args.extend_from_slice(&PATIENT);
    let (code, stdout, stderr) = run("launch", &out, &args, &[]);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stdout.contains(&format!(
            "wrote trajectory.csv, metrics.json, flight.mcap, latency.json, latency.md, latency.hlog to {d}"
        )),
        "{stdout}"
    );
    // A 1000-tick flight samples the memory at its last tick, and says so.
    let md = std::fs::read_to_string(out.join("latency.md")).expect("latency.md");
    assert!(
        md.contains("| process | RSS after 1000 ticks [kB] | RSS at the end [kB] |"),
        "{md}"
    );
}

#[test]
fn sigterm_and_sigint_end_live_with_128_plus_the_signal() {
    let _lock = quad_e2e::serial::shared();
    for (sig, code) in [(libc::SIGTERM, 143), (libc::SIGINT, 130)] {
        let out = out_dir(&format!("live-sig{sig}"));
        let mut args = vec!["--scenario", "B", "--duration", "600", "--rate", "200"];
        args.extend_from_slice(&PATIENT);
        let mut l = Launched::start("launch", &out, &args, &[]);
        l.wait_flying(LIMIT);
        let run_id = l
            .stderr()
            .lines()
            .find_map(|x| {
                x.strip_prefix("orchestrator: run ")
                    .and_then(|r| r.split(':').next())
                    .map(str::to_string)
            })
            .expect("run id on stderr");
        let watch = out.join("live");
        std::fs::create_dir_all(&watch).expect("live folder");
        let mut c = std::process::Command::new(quad_e2e::bin("orchestrator"));
        c.args(["live", &run_id, "--addr", "127.0.0.1:0", "--idle", "30"]);
        let se = std::fs::File::create(watch.join("stderr")).expect("stderr file");
        c.stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(se);
        let mut live = c.spawn().expect("spawn live");
        let read = || std::fs::read_to_string(watch.join("stderr")).unwrap_or_default();
        let start = Instant::now();
        while !read().contains("live view of run") {
            assert!(
                live.try_wait().expect("try_wait").is_none(),
                "live ended: {}",
                read()
            );
            assert!(start.elapsed() < LIMIT, "live never served: {}", read());
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(signal(live.id(), sig));
        let st = wait_child(&mut live, LIMIT).expect("live stops after a signal");
        assert_eq!(st.code(), Some(code), "live: {st:?} {}", read());
        assert!(
            read().contains(&format!("stopped by signal {sig}")),
            "{}",
            read()
        );
        assert!(signal(l.pid(), sig));
        let st = l.wait_exit(LIMIT).expect("launch stops after a signal");
        assert_eq!(st.code(), Some(code), "launch: {st:?} {}", l.stderr());
        assert_gone(&run_id);
    }
}

/// Wait for `c` to exit, at most `limit`.
fn wait_child(c: &mut std::process::Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if let Some(st) = c.try_wait().expect("try_wait") {
            return Some(st);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = c.kill();
    None
}

/// Nothing of run `run_id` is left (processes, iceoryx2 resources).
fn assert_gone(run_id: &str) {
    let clean = wait_for(Duration::from_secs(2), || {
        run_processes(run_id).is_empty() && leftovers(run_id).is_empty()
    });
    assert!(clean.is_some(), "run {run_id} left {:?}", leftovers(run_id));
}
