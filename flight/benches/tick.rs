//! Criterion benchmark of the whole in-process tick (plant + estimator +
//! controller), with RK4 and with Dormand-Prince, on scenario B.
//! Target (issue 2): RK4 tick median <= 2 us, Dormand-Prince <= 5 us.

use criterion::{criterion_group, criterion_main, Criterion};
use quad_flight::config::{self, parse_set, Overrides, Scenario};
use quad_flight::Flight;

fn flight(integrator: &str, controller: &str) -> Flight {
    let o = Overrides {
        scenario: Some(Scenario::B),
        config_file: None,
        sets: vec![
            parse_set(&format!("plant.integrator.kind={integrator}")).expect("set"),
            parse_set(&format!("controller={controller}")).expect("set"),
            // a long flight so the bench never runs past its end
            parse_set("duration_s=1e5").expect("set"),
        ],
    };
    Flight::new(&config::load(&o).expect("config"))
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("tick");
    for (integ, ctl) in [
        ("rk4", "nsmc"),
        ("dopri5", "nsmc"),
        ("rk4", "smc"),
        ("rk4", "pid"),
    ] {
        let base = flight(integ, ctl);
        g.bench_function(format!("{ctl}_{integ}"), |b| {
            // restart from the initial state periodically so the flight stays on the scenario
            let mut f = base.clone();
            b.iter(|| {
                if f.tick() >= 60_000 {
                    f = base.clone();
                }
                std::hint::black_box(f.step().expect("tick"))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
