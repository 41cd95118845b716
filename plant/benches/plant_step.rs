//! Cost of one plant tick: `advance` with RK4 and with Dormand-Prince, and `measure`.

use criterion::{criterion_group, criterion_main, Criterion};
use quad_common::idx::*;
use quad_plant::{IntegratorKind, Plant, PlantConfig};
use std::hint::black_box;

fn cfg(kind: IntegratorKind) -> PlantConfig {
    let mut c = PlantConfig::default();
    c.integrator.kind = kind;
    c.initial_state[PHI] = 0.1;
    c.initial_state[THETA] = -0.1;
    c.initial_state[Z] = 1.0;
    c
}

fn bench(c: &mut Criterion) {
    let hover = {
        let p = PlantConfig::default().params;
        [1e-4, -1e-4, 1e-5, p.mass_kg * p.gravity_mps2]
    };
    for (name, kind) in [
        ("advance_rk4", IntegratorKind::Rk4),
        ("advance_dopri5", IntegratorKind::Dopri5),
    ] {
        let cfg = cfg(kind);
        let start = Plant::new(&cfg, 1, 1e-3);
        c.bench_function(name, |b| {
            let mut plant = start.clone();
            let mut n = 0u32;
            b.iter(|| {
                // Restart periodically so the state stays in flight conditions.
                n += 1;
                if n == 10_000 {
                    n = 0;
                    plant = start.clone();
                }
                black_box(plant.advance(black_box(hover)))
            })
        });
    }
    let mut plant = Plant::new(&cfg(IntegratorKind::Rk4), 1, 1e-3);
    c.bench_function("measure", |b| b.iter(|| black_box(plant.measure())));
}

criterion_group!(benches, bench);
criterion_main!(benches);
