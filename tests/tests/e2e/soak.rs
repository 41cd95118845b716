//! Soak: one million lockstep ticks through the pipeline. Zero lost samples,
//! resident memory flat from start to end in every process (both figures
//! printed), and the `sim` equality still holding. About a minute.

use std::io::Read;
use std::path::Path;
use std::time::Duration;

use quad_e2e::{orchestrator, out_dir, read_json, stderr};

fn same_file(a: &Path, b: &Path) -> bool {
    let (Ok(fa), Ok(fb)) = (std::fs::File::open(a), std::fs::File::open(b)) else {
        return false;
    };
    let (mut ra, mut rb) = (
        std::io::BufReader::with_capacity(1 << 20, fa),
        std::io::BufReader::with_capacity(1 << 20, fb),
    );
    let (mut ba, mut bb) = (vec![0u8; 1 << 20], vec![0u8; 1 << 20]);
    loop {
        let (na, nb) = (ra.read(&mut ba).unwrap_or(0), rb.read(&mut bb).unwrap_or(0));
        if na != nb {
            // Short reads can differ; fall back to exact-size reads.
            return read_all(a) == read_all(b);
        }
        if na == 0 {
            return true;
        }
        if ba[..na] != bb[..nb] {
            return false;
        }
    }
}

fn read_all(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_default()
}

#[test]
fn soak_one_million_lockstep_ticks() {
    let _lock = quad_e2e::serial::shared();
    let limit = Duration::from_secs(600);
    let (l, s) = (out_dir("soak-launch"), out_dir("soak-sim"));
    // Without flight.mcap: two 3.1 GB logs are not what this tests, and the
    // log's writer grows by its chunk index (one entry per 8 MiB, see
    // `record/src/mcap.rs`) and warms up over its first chunk,
    // after the 1000-tick sample this compares with.
    let args = [
        "--scenario",
        "B",
        "--duration",
        "1000",
        "--seed",
        "9",
        "--no-mcap",
    ];
    let mut a = vec!["launch", "--out", l.to_str().expect("utf8")];
    a.extend_from_slice(&args);
    // Not about timing: a deadline other tests running beside it cannot make it miss.
    a.extend_from_slice(&["--tick-timeout-ms", "10000"]);
    let o = orchestrator(&a, limit);
    assert!(o.status.success(), "launch failed: {}", stderr(&o));
    let mut a = vec!["sim", "--out", s.to_str().expect("utf8")];
    a.extend_from_slice(&args);
    let o = orchestrator(&a, limit);
    assert!(o.status.success(), "sim failed: {}", stderr(&o));

    let rep = read_json(&l.join("latency.json"));
    assert_eq!(rep["complete"], true);
    assert_eq!(rep["ticks_completed"].as_u64(), Some(1_000_000));
    for k in ["lost_samples", "duplicate_samples", "out_of_order_samples"] {
        assert_eq!(rep[k].as_u64(), Some(0), "{k}");
    }
    println!(
        "soak: {:.0} ticks/s, end-to-end p50 {} ns",
        rep["ticks_per_s"].as_f64().unwrap_or(0.0),
        rep["histograms"]["tick.end_to_end"]["p50_ns"]
    );
    let mem = rep["memory"].as_array().expect("memory figures");
    assert_eq!(mem.len(), 4, "orchestrator and three stages: {mem:?}");
    for m in mem {
        let (p, a, b) = (
            m["process"].as_str().unwrap_or("?"),
            m["rss_kb_start"].as_u64().unwrap_or(0),
            m["rss_kb_end"].as_u64().unwrap_or(u64::MAX),
        );
        println!("soak: {p}: RSS {a} kB after 20 000 ticks, {b} kB after 1 000 000");
        assert!(a > 0, "{p}: RSS measured");
        assert!(
            b <= a + (a / 50).max(1024),
            "{p}: resident memory grew from {a} kB to {b} kB"
        );
    }
    assert!(
        same_file(&l.join("trajectory.csv"), &s.join("trajectory.csv")),
        "launch equals sim over a million ticks"
    );
    // The two trajectories are about 0.8 GB each.
    let _ = std::fs::remove_dir_all(&l);
    let _ = std::fs::remove_dir_all(&s);
}
