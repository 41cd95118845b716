//! Cost of one SMO tick: `Estimator::correct` followed by `Estimator::propagate`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use quad_common::{Measurement, QuadParams};
use quad_estimator::{Estimator, EstimatorConfig, EstimatorKind};

fn bench(c: &mut Criterion) {
    let p = QuadParams::default();
    for (name, kind) in [("smo", EstimatorKind::Smo), ("fd", EstimatorKind::Fd)] {
        let mut est = Estimator::new(kind, &EstimatorConfig::default(), &p, 1e-3);
        let mut k = 0u64;
        let u = [1e-3, -2e-3, 1e-4, p.mass_kg * p.gravity_mps2];
        c.bench_function(&format!("estimator_correct_propagate_{name}"), |b| {
            b.iter(|| {
                k += 1;
                let t = k as f64 * 1e-3;
                let m = Measurement {
                    angles: [0.3 * (2.0 * t).sin(), 0.1, -0.05],
                    ..Measurement::default()
                };
                let e = est.correct(black_box(&m));
                est.propagate(black_box(u));
                black_box(e)
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
