//! Tests of [`Plant`](crate::Plant).

use super::*;

/// A simple stabilising PD on the true attitude and altitude, to keep runs bounded.
fn pd(x: &State, p: &QuadParams) -> [f64; 4] {
    let c = p.coeffs();
    let kp = 25.0;
    let kd = 10.0;
    let a = |e: f64, de: f64| -kp * e - kd * de;
    [
        a(x[PHI], x[PHIDOT]) / c.c6,
        a(x[THETA], x[THETADOT]) / c.c7,
        a(x[PSI], x[PSIDOT]) / c.c8,
        p.mass_kg * (p.gravity_mps2 - 4.0 * x[Z] - 4.0 * x[ZDOT]),
    ]
}

fn tilted() -> PlantConfig {
    let mut cfg = PlantConfig::default();
    cfg.initial_state[PHI] = 17f64.to_radians();
    cfg.initial_state[THETA] = 17f64.to_radians();
    cfg.initial_state[X] = 3.0;
    cfg.initial_state[Y] = 3.0;
    cfg
}

fn run(plant: &mut Plant, n: usize) -> Vec<[f64; 12]> {
    let p = plant.params;
    let mut out = Vec::new();
    for _ in 0..n {
        let m = plant.measure();
        let mut u = pd(&plant.state(), &p);
        u[0] += 1e-3 * m.angles[0]; // make the measurement stream matter
        plant.advance(u).unwrap();
        out.push(plant.snapshot().state);
    }
    out
}

#[test]
fn hover_stays_put_without_noise() {
    let mut cfg = PlantConfig::default();
    cfg.noise.enabled = false;
    cfg.initial_state[Z] = 2.0;
    for kind in [IntegratorKind::Rk4, IntegratorKind::Dopri5] {
        cfg.integrator.kind = kind;
        let mut plant = Plant::new(&cfg, 0, 1e-3);
        let u = [0.0, 0.0, 0.0, cfg.params.mass_kg * cfg.params.gravity_mps2];
        for _ in 0..1000 {
            let info = plant.advance(u).unwrap();
            assert_eq!(info.disturbance, [0.0; 6]);
            assert!(info.omega.abs() < 1e-9);
        }
        let x = plant.state();
        assert!((x[Z] - 2.0).abs() < 1e-9, "{kind:?}: z = {}", x[Z]);
        assert!((plant.time_s() - 1.0).abs() < 1e-15);
        assert_eq!(plant.ticks(), 1000);
    }
}

/// docs/decisions.md I1: at 1 ms, one RK4 step and adaptive Dormand-Prince
/// agree to about 1e-11 in the states. Checked over 1 s from the 17 deg tilt
/// with noise and a PD loop, same seed.
#[test]
fn rk4_and_dopri5_agree_on_the_plant() {
    let mut cfg = tilted();
    cfg.integrator.kind = IntegratorKind::Rk4;
    let mut a = Plant::new(&cfg, 5, 1e-3);
    cfg.integrator.kind = IntegratorKind::Dopri5;
    let mut b = Plant::new(&cfg, 5, 1e-3);
    let mut max_diff: f64 = 0.0;
    let mut substeps = 0;
    for _ in 0..1000 {
        let (ma, mb) = (a.measure(), b.measure());
        // Same seed: the same measurement-noise realisation on both plants.
        let (xa, xb) = (a.state(), b.state());
        assert!(((ma.angles[0] - xa[PHI]) - (mb.angles[0] - xb[PHI])).abs() < 1e-15);
        // Same input for both (from the RK4 plant), so only integration differs.
        let u = pd(&a.state(), &cfg.params);
        a.advance(u).unwrap();
        let info = b.advance(u).unwrap();
        substeps += info.stats.accepted + info.stats.rejected;
        max_diff = max_diff.max((a.state() - b.state()).amax());
    }
    eprintln!("max |x_rk4 - x_dopri5| over 1 s = {max_diff:e}, dopri5 substeps = {substeps}");
    assert!(max_diff < 1e-10, "max |x_rk4 - x_dopri5| = {max_diff:e}");
    assert!(
        max_diff > 0.0,
        "the two integrators are not the same computation"
    );
    assert!(substeps >= 1000);
}

#[test]
fn snapshot_restore_is_bit_for_bit() {
    let cfg = tilted();
    let mut a = Plant::new(&cfg, 77, 1e-3);
    run(&mut a, 150);
    let snap = a.snapshot();
    let cont_a = run(&mut a, 200);
    let end_a = a.snapshot();

    // "Restarted process": a fresh plant with the same config, seed and dt.
    let mut b = Plant::new(&cfg, 77, 1e-3);
    b.restore(&snap);
    assert_eq!(b.time_s(), snap.time_s);
    let cont_b = run(&mut b, 200);
    assert_eq!(cont_a, cont_b);
    assert_eq!(end_a, b.snapshot());

    // A clone continues identically too.
    let mut c = a.clone();
    assert_eq!(run(&mut a, 10), run(&mut c, 10));
}

#[test]
fn same_seed_same_run_different_seed_different_run() {
    let cfg = tilted();
    let r1 = run(&mut Plant::new(&cfg, 3, 1e-3), 100);
    let r2 = run(&mut Plant::new(&cfg, 3, 1e-3), 100);
    let r3 = run(&mut Plant::new(&cfg, 4, 1e-3), 100);
    assert_eq!(r1, r2);
    assert_ne!(r1, r3);
}

#[test]
fn divergence_is_reported_with_time_and_component() {
    let mut cfg = PlantConfig::default();
    cfg.noise.enabled = false;
    for kind in [IntegratorKind::Rk4, IntegratorKind::Dopri5] {
        cfg.integrator.kind = kind;
        let mut plant = Plant::new(&cfg, 0, 1e-3);
        // 1e6 N on 0.23 kg: zdot grows by ~4348 m/s per tick, passes 1e4 m/s in tick 3.
        let u = [0.0, 0.0, 0.0, 1e6];
        plant.advance(u).unwrap();
        plant.advance(u).unwrap();
        let before = plant.state();
        let err = plant.advance(u).unwrap_err();
        match err {
            PlantError::Diverged { t_s, what, value } => {
                assert!((t_s - 3e-3).abs() < 1e-15, "{kind:?}: t = {t_s}");
                assert_eq!(what, "zdot");
                assert!(value > MAX_ABS_VEL_MPS);
            }
            other => panic!("{kind:?}: expected divergence, got {other:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains("0.003000 s") && msg.contains("zdot"), "{msg}");
        assert_eq!(
            plant.state(),
            before,
            "state left at the start of the failed tick"
        );
        assert_eq!(plant.ticks(), 2);

        // NaN input: non-finite detected in the first tick.
        let mut plant = Plant::new(&cfg, 0, 1e-3);
        let err = plant.advance([f64::NAN, 0.0, 0.0, 2.0]).unwrap_err();
        assert!(
            matches!(err, PlantError::Diverged { t_s, .. } if (t_s - 1e-3).abs() < 1e-15),
            "{kind:?}: {err:?}"
        );
    }
}

#[test]
fn measure_uses_current_state_and_disabled_noise_is_truth() {
    let mut cfg = tilted();
    cfg.noise.enabled = false;
    let mut plant = Plant::new(&cfg, 1, 1e-3);
    let m = plant.measure();
    assert_eq!(m.angles[0], 17f64.to_radians());
    assert_eq!(m.pos, [3.0, 3.0, 0.0]);
    plant.advance([0.0, 0.0, 0.0, 3.0]).unwrap();
    let x = plant.state();
    let m = plant.measure();
    assert_eq!(m.angles, [x[PHI], x[THETA], x[PSI]]);
    assert_eq!(m.vel, [x[XDOT], x[YDOT], x[ZDOT]]);
}

#[test]
fn omega_follows_the_inverse_mixing() {
    let cfg = PlantConfig::default();
    let mut plant = Plant::new(&cfg, 1, 1e-3);
    let u = [0.0, 0.0, 1e-3, 2.254];
    let info = plant.advance(u).unwrap();
    assert_eq!(info.omega, mixing::residual_omega(u, &cfg.params));
    assert!(
        info.omega > 0.0,
        "positive yaw input speeds up rotors 2 and 4"
    );
}

#[test]
fn config_validation_prefixes_sections() {
    assert!(PlantConfig::default().validate().is_ok());
    let mut c = PlantConfig::default();
    c.params.mass_kg = 0.0;
    assert_eq!(c.validate().unwrap_err().field, "params.mass_kg");
    let mut c = PlantConfig::default();
    c.integrator.rtol = -1.0;
    assert_eq!(c.validate().unwrap_err().field, "integrator.rtol");
    let mut c = PlantConfig::default();
    c.noise.pos_std_m = -1.0;
    assert_eq!(c.validate().unwrap_err().field, "noise.pos_std_m");
    let mut c = PlantConfig::default();
    c.initial_state[7] = f64::NAN;
    assert_eq!(c.validate().unwrap_err().field, "initial_state[7]");
}

/// The AVX2 build of `advance` (chosen at run time) gives the baseline
/// build's bits, tick by tick: from a tilt beyond `pi/4` (the `libm`
/// fallback of `sin_cos3`) through small angles (its vector path), with
/// both integrators. On a CPU without AVX2 only the baseline runs anyway.
#[cfg(target_arch = "x86_64")]
#[test]
fn the_avx2_build_of_advance_gives_the_baseline_bits() {
    if !std::arch::is_x86_feature_detected!("avx2") {
        return;
    }
    for kind in [IntegratorKind::Dopri5, IntegratorKind::Rk4] {
        let mut cfg = tilted();
        cfg.initial_state[PHI] = 50f64.to_radians();
        cfg.integrator.kind = kind;
        let mut base = Plant::new(&cfg, 11, 1e-3);
        let mut avx = base.clone();
        let p = base.params;
        for k in 0..3000 {
            let u = pd(&base.x, &p);
            let a = base.advance_impl(u);
            // SAFETY: this CPU has AVX2 (checked above).
            let b = unsafe { avx.advance_avx2(u) };
            assert_eq!(a, b, "{kind:?} tick {k}");
            let bits = |x: &State| x.map(f64::to_bits);
            assert_eq!(bits(&base.x), bits(&avx.x), "{kind:?} tick {k}");
        }
        // Both paths of sin_cos3 were flown: the tilt came below pi/4.
        assert!(base.x[PHI].abs() < 0.5, "{kind:?}: phi {}", base.x[PHI]);
    }
}

#[test]
fn the_bounds_check_fails_exactly_where_a_component_is_out_and_names_the_first() {
    let t_s = 0.5;
    let inside = State::from_fn(|i, _| LIMITS[i] * if i % 2 == 0 { 1.0 } else { -1.0 });
    assert!(within_bounds(&inside), "|x_i| = limit is inside");
    assert_eq!(check_bounds(&inside, t_s), Ok(()));
    for i in 0..12 {
        for bad in [
            LIMITS[i].next_up(),
            -LIMITS[i].next_up(),
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            let mut x = inside;
            x[i] = bad;
            // A second culprit after the first: the first is named.
            if i < 11 {
                x[11] = f64::NAN;
            }
            assert!(!within_bounds(&x), "component {i} = {bad}");
            match check_bounds(&x, t_s) {
                Err(PlantError::Diverged {
                    t_s: t,
                    what,
                    value,
                }) => {
                    assert_eq!((t, what), (t_s, STATE_NAMES[i]), "component {i} = {bad}");
                    assert_eq!(value.to_bits(), bad.to_bits());
                }
                other => panic!("component {i} = {bad}: {other:?}"),
            }
        }
    }
}
