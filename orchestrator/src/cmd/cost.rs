//! `orchestrator cost`: the exact tier of the latency gate. Flies a short
//! lockstep `launch` with blocking waits whose three stage processes each run
//! under `valgrind --tool=callgrind` (wrappers in a stage folder of the
//! output, handed to `--stage-dir`; the orchestrator itself runs natively),
//! and writes `cost.json` and `cost.md`: instructions per tick of each
//! stage's compute and transport work ([`quad_latency::cost::LINES`]).
//! `compare-cost` judges two of them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use quad_latency::cost::{self, CostReport, COST_VERSION};

use crate::error::CliError;
use crate::say;

/// The stage processes profiled.
const STAGES: [&str; 3] = ["plant", "estimator", "controller"];

/// The exact tier: instructions per tick of each stage's compute and transport, under callgrind.
#[derive(Debug, clap::Args)]
pub struct CostArgs {
    /// Built-in scenario (A, B or C).
    #[arg(long, default_value = "B", value_parser = ["A", "B", "C"])]
    pub scenario: String,
    /// Control law.
    #[arg(long, default_value = "nsmc", value_parser = ["nsmc", "smc", "pid"])]
    pub controller: String,
    /// Flight duration [s]: the instructions are divided by the ticks, so a
    /// second is enough (the stages run some 50 times slower under callgrind).
    #[arg(long, default_value_t = 1.0)]
    pub duration: f64,
    /// Config overrides handed to `launch` (repeatable), e.g. `--set plant.noise.enabled=false`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// The valgrind program.
    #[arg(long, default_value = "valgrind")]
    pub valgrind: PathBuf,
    /// Folder for cost.json, cost.md, the profiles and the run.
    #[arg(long, default_value = "out/cost")]
    pub out: PathBuf,
}

/// Fly, profile, count, write.
pub fn cost(a: &CostArgs) -> Result<(), CliError> {
    if !(a.duration.is_finite() && a.duration > 0.0 && a.duration <= 60.0) {
        return Err(CliError::Usage(format!(
            "--duration {}: between 0 and 60 s (1 is plenty)",
            a.duration
        )));
    }
    let valgrind = tool_version(&a.valgrind)?;
    super::prepare_out(&a.out)?;
    for old in std::fs::read_dir(&a.out)
        .map_err(CliError::write(&a.out))?
        .flatten()
    {
        if old.file_name().to_string_lossy().starts_with("callgrind.") {
            std::fs::remove_file(old.path()).map_err(CliError::write(&old.path()))?;
        }
    }
    let exe = std::env::current_exe().map_err(|e| CliError::Failed(format!("this binary: {e}")))?;
    let stages = wrappers(a, &exe)?;
    let run = a.out.join("run");
    let mut cmd = Command::new(&exe);
    cmd.arg("launch")
        .args(["--scenario", &a.scenario, "--controller", &a.controller])
        .args(["--duration", &a.duration.to_string()])
        .args(["--placement", "one-core", "--wait", "block", "--no-mcap"])
        .args(["--tick-timeout-ms", "600000"])
        .args([
            "--set",
            "pipeline.floor_ms=0",
            "--set",
            "pipeline.stall_probe=off",
        ])
        .args(["--set", "pipeline.connect_timeout_ms=600000"]);
    for s in &a.set {
        cmd.args(["--set", s]);
    }
    cmd.arg("--stage-dir").arg(&stages).arg("--out").arg(&run);
    let command = format!("{cmd:?}");
    say!(
        "cost: flying {} s of scenario {} ({}) with each stage under callgrind ...",
        a.duration,
        a.scenario,
        a.controller
    );
    let o = cmd
        .output()
        .map_err(|e| CliError::Failed(format!("{}: {e}", exe.display())))?;
    let log = a.out.join("launch.log");
    std::fs::write(&log, [&o.stdout[..], &o.stderr[..]].concat()).map_err(CliError::write(&log))?;
    if !o.status.success() {
        return Err(CliError::Failed(format!(
            "the profiled launch failed ({}); its output: {}",
            o.status,
            log.display()
        )));
    }
    let report = report(a, &run, valgrind, command)?;
    write(&a.out, &report)
}

/// `PROGRAM --version`, or a usage error saying what to install.
fn tool_version(program: &Path) -> Result<String, CliError> {
    let missing = |why: String| {
        CliError::Usage(format!(
            "cost needs valgrind's callgrind ({} {why}; Debian: apt-get install valgrind)",
            program.display()
        ))
    };
    let o = Command::new(program)
        .arg("--version")
        .output()
        .map_err(|e| missing(format!("cannot run: {e}")))?;
    if !o.status.success() {
        return Err(missing(format!("--version exited {}", o.status)));
    }
    Ok(String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// A stage folder whose `plant`, `estimator` and `controller` run this
/// build's stage programs under callgrind, each profile to `OUT/callgrind.NAME.PID`.
fn wrappers(a: &CostArgs, exe: &Path) -> Result<PathBuf, CliError> {
    use std::os::unix::fs::PermissionsExt;
    let bin = exe.parent().unwrap_or(Path::new("."));
    let out = std::fs::canonicalize(&a.out).map_err(CliError::write(&a.out))?;
    let dir = out.join("stages");
    std::fs::create_dir_all(&dir).map_err(CliError::write(&dir))?;
    let quote = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', r"'\''"));
    for name in STAGES {
        let real = bin.join(name);
        let profile = out.join(format!("callgrind.{name}.%p"));
        let script = format!(
            "#!/bin/sh\n# {name} under callgrind, for `orchestrator cost`.\nexec {} --tool=callgrind --quiet --callgrind-out-file={} {} \"$@\"\n",
            quote(&a.valgrind),
            quote(&profile),
            quote(&real)
        );
        let path = dir.join(name);
        std::fs::write(&path, script).map_err(CliError::write(&path))?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))
            .map_err(CliError::write(&path))?;
    }
    Ok(dir)
}

/// The report of the run in `run` from the profiles beside it.
fn report(
    a: &CostArgs,
    run: &Path,
    valgrind: String,
    command: String,
) -> Result<CostReport, CliError> {
    let latency = read_json(&run.join("latency.json"))?;
    let ticks = latency["ticks_completed"].as_u64().unwrap_or(0);
    let mut by_process = BTreeMap::new();
    for name in STAGES {
        by_process.insert(name.to_string(), profile_of(&a.out, name)?);
    }
    let lines = cost::lines(ticks, &by_process).map_err(|e| CliError::Failed(e.to_string()))?;
    let field = |k: &str| latency[k].as_str().unwrap_or("").to_string();
    let flight = BTreeMap::from([
        ("scenario".to_string(), a.scenario.clone()),
        ("controller".to_string(), field("controller")),
        ("observer".to_string(), field("observer")),
        ("set".to_string(), a.set.join(" ")),
    ]);
    Ok(CostReport {
        version: COST_VERSION,
        build: quad_sweep::build::tool_version(),
        flight,
        ticks,
        valgrind,
        command,
        lines,
    })
}

/// The inclusive counts of the stage run's profile (the one whose command
/// names a run id: a stage program may also have been run to ask its
/// protocol version).
fn profile_of(out: &Path, name: &str) -> Result<BTreeMap<String, u64>, CliError> {
    let prefix = format!("callgrind.{name}.");
    let mut found = None;
    for e in std::fs::read_dir(out)
        .map_err(CliError::write(out))?
        .flatten()
    {
        let p = e.path();
        if !e.file_name().to_string_lossy().starts_with(&prefix) {
            continue;
        }
        let text = std::fs::read_to_string(&p).map_err(CliError::write(&p))?;
        if text
            .lines()
            .any(|l| l.starts_with("cmd:") && l.contains("--run-id"))
        {
            found = Some((p, text));
        }
    }
    let Some((_, text)) = found else {
        return Err(CliError::Failed(format!(
            "no callgrind profile of the {name} run in {}",
            out.display()
        )));
    };
    Ok(cost::inclusive_counts(&text))
}

fn read_json(path: &Path) -> Result<serde_json::Value, CliError> {
    let text = std::fs::read_to_string(path).map_err(CliError::write(path))?;
    serde_json::from_str(&text).map_err(|e| CliError::Failed(format!("{}: {e}", path.display())))
}

/// `cost.json` and `cost.md`, and the table on stdout.
fn write(out: &Path, r: &CostReport) -> Result<(), CliError> {
    let json = serde_json::to_string_pretty(r).map_err(|e| CliError::Failed(e.to_string()))?;
    let path = out.join("cost.json");
    std::fs::write(&path, json + "\n").map_err(CliError::write(&path))?;
    let mut md = format!(
        "# Instructions per tick\n\n{} ticks of scenario {} ({}), each stage under callgrind ({}); {}.\n\n| line | instructions/tick | gated |\n|---|---:|---|\n",
        r.ticks, r.flight["scenario"], r.flight["controller"], r.valgrind, r.build
    );
    for l in &r.lines {
        md.push_str(&format!(
            "| {} | {:.1} | {} |\n",
            l.name,
            l.per_tick,
            if l.gated {
                "yes"
            } else {
                "no: polls depend on timing"
            }
        ));
    }
    let path = out.join("cost.md");
    std::fs::write(&path, &md).map_err(CliError::write(&path))?;
    say!("{md}");
    say!("wrote cost.json, cost.md to {}", out.display());
    Ok(())
}
