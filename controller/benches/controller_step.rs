//! Cost of one `Controller::step` (NSMC, SMC, PID) and of `Trajectory::eval`,
//! on scenario B of the shared catalog (`quad_common::scenario`).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use quad_common::scenario::Scenario;
use quad_common::{Estimate, QuadParams};
use quad_controller::{Controller, ControllerConfig, ControllerKind, Trajectory};

fn bench(c: &mut Criterion) {
    let p = QuadParams::default();
    // Scenario B's tour (docs/decisions.md SC-B), from the shared catalog.
    let spec = Scenario::B.spec();
    let tr = Trajectory::from(spec.reference);
    let cfg = ControllerConfig {
        horizontal_loop: spec.horizontal_loop,
        ..ControllerConfig::default()
    };
    let est = Estimate {
        angles: [0.05, -0.03, 0.01],
        rates: [0.2, -0.1, 0.05],
        angle_dot: [0.21, -0.11, 0.05],
        accel_corr: [0.1, -0.1, 0.0],
        pos: [3.5, 3.2, 0.4],
        vel: [0.3, 0.1, 0.2],
    };
    for (name, kind) in [
        ("nsmc", ControllerKind::Nsmc),
        ("smc", ControllerKind::Smc),
        ("pid", ControllerKind::Pid),
    ] {
        let mut ctl = Controller::new(kind, &cfg, &p, 1e-3);
        let r = tr.eval(5.0);
        c.bench_function(&format!("controller_step_{name}"), |b| {
            b.iter(|| ctl.step(black_box(&est), black_box(&r)))
        });
    }
    let mut t = 0.0;
    c.bench_function("trajectory_eval_min_jerk", |b| {
        b.iter(|| {
            t = (t + 1e-3) % 40.0;
            tr.eval(black_box(t))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
