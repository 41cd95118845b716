//! Criterion benchmark of the whole in-process tick (plant + estimator +
//! controller), with RK4 and with Dormand-Prince, on scenario B.
//! Target: RK4 tick median <= 2 us, Dormand-Prince <= 5 us.
//!
//! `tick/a_*`: the four flights of `sweeps/throughput-a.toml` (scenario A,
//! Dormand-Prince, each law with its observer), whose mean is the per-tick
//! cost of the sweep's throughput target
//! (`scripts/sweep_throughput.py`).
//!
//! `tick/a_*_metrics`: the same four flights with what the sweep's
//! metrics-only sink adds a tick (the row handed to the incremental
//! metrics [`Accumulator`], a new accumulator and its `finish` every flight
//! of 5 000 ticks): a sweep flight's whole per-tick work.

use criterion::{criterion_group, criterion_main, Criterion};
use quad_flight::config::{self, parse_set, Overrides, Scenario};
use quad_flight::metrics::Accumulator;
use quad_flight::Flight;

fn flight(
    scenario: Scenario,
    integrator: &str,
    controller: &str,
    observer: Option<&str>,
) -> Flight {
    let mut sets = vec![
        parse_set(&format!("plant.integrator.kind={integrator}")).expect("set"),
        parse_set(&format!("controller={controller}")).expect("set"),
        // a long flight so the bench never runs past its end
        parse_set("duration_s=1e5").expect("set"),
    ];
    if let Some(o) = observer {
        sets.push(parse_set(&format!("observer={o}")).expect("set"));
    }
    let o = Overrides {
        scenario: Some(scenario),
        config_file: None,
        sets,
    };
    Flight::new(&config::load(&o).expect("config"))
}

/// The four (controller, observer) flights of `sweeps/throughput-a.toml`.
const SWEEP_FLIGHTS: [(&str, &str); 4] = [
    ("nsmc", "smo"),
    ("smc", "fd"),
    ("smc", "gyro"),
    ("pid", "gyro"),
];
/// Its flights' length: scenario A, 5 s at 1 kHz.
const SWEEP_TICKS: u64 = 5_000;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("tick");
    // (name, flight, restart tick)
    let mut cases: Vec<(String, Flight, u64)> = [
        ("rk4", "nsmc"),
        ("dopri5", "nsmc"),
        ("rk4", "smc"),
        ("rk4", "pid"),
    ]
    .into_iter()
    .map(|(integ, ctl)| {
        let f = flight(Scenario::B, integ, ctl, None);
        (format!("{ctl}_{integ}"), f, 60_000)
    })
    .collect();
    for (ctl, obs) in SWEEP_FLIGHTS {
        let f = flight(Scenario::A, "dopri5", ctl, Some(obs));
        // restarted at the sweep's flight length
        cases.push((format!("a_{ctl}_{obs}"), f, SWEEP_TICKS));
    }
    for (name, base, restart) in cases {
        g.bench_function(name, |b| {
            // restart from the initial state periodically so the flight stays on the scenario
            let mut f = base.clone();
            b.iter(|| {
                if f.tick() >= restart {
                    f = base.clone();
                }
                std::hint::black_box(f.step().expect("tick"))
            })
        });
    }
    for (ctl, obs) in SWEEP_FLIGHTS {
        let base = flight(Scenario::A, "dopri5", ctl, Some(obs));
        g.bench_function(format!("a_{ctl}_{obs}_metrics"), |b| {
            let dt_s = base.plant.dt_s();
            let mut f = base.clone();
            let mut acc = Accumulator::new(dt_s);
            b.iter(|| {
                if f.tick() >= SWEEP_TICKS {
                    std::hint::black_box(acc.finish());
                    f = base.clone();
                    acc = Accumulator::new(dt_s);
                }
                acc.push(&f.step().expect("tick"));
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
