#![allow(clippy::needless_range_loop)]
use super::*;

const DT: f64 = 1e-3;

fn hover_u(p: &QuadParams) -> [f64; 4] {
    [0.0, 0.0, 0.0, p.mass_kg * p.gravity_mps2]
}

/// Truth: rigid-body attitude of eq (5) (no disturbance) integrated by RK4
/// with 10 sub-steps per control tick, under a known smooth input.
struct Truth {
    c: Coeffs,
    p: QuadParams,
    angles: [f64; 3],
    rates: [f64; 3],
}

impl Truth {
    fn input(&self, t: f64) -> [f64; 4] {
        [
            0.02 * (3.0 * t).sin(),
            0.015 * (2.0 * t).cos(),
            0.01 * t.sin(),
            self.p.mass_kg * self.p.gravity_mps2,
        ]
    }

    fn step(&mut self, u: [f64; 4], dt: f64) {
        let omega = residual_omega(u, &self.p);
        let n = 10;
        let h = dt / n as f64;
        let f = |r: [f64; 3]| self.c.angular_accel(r, u, omega);
        for _ in 0..n {
            let r0 = self.rates;
            let k1 = f(r0);
            let r1 = std::array::from_fn(|i| r0[i] + 0.5 * h * k1[i]);
            let k2 = f(r1);
            let r2 = std::array::from_fn(|i| r0[i] + 0.5 * h * k2[i]);
            let k3 = f(r2);
            let r3 = std::array::from_fn(|i| r0[i] + h * k3[i]);
            let k4 = f(r3);
            for i in 0..3 {
                // angle' = rate: RK4 stages of the angle use the rate stages.
                self.angles[i] += h / 6.0 * (r0[i] + 2.0 * r1[i] + 2.0 * r2[i] + r3[i]);
                self.rates[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
}

#[test]
fn smo_rates_converge_on_rigid_body_motion() {
    let p = QuadParams::default();
    let mut truth = Truth {
        c: p.coeffs(),
        p,
        angles: [0.1, -0.05, 0.2],
        rates: [0.5, -0.3, 0.2],
    };
    let mut est = Estimator::new(EstimatorKind::Smo, &EstimatorConfig::default(), &p, DT);
    let mut max_err_late = 0.0f64;
    let mut max_angle_err_late = 0.0f64;
    for k in 0..3000 {
        let t = k as f64 * DT;
        let m = Measurement {
            angles: truth.angles,
            ..Measurement::default()
        };
        let e = est.correct(&m);
        if t >= 1.0 {
            for j in 0..3 {
                max_err_late = max_err_late.max((e.rates[j] - truth.rates[j]).abs());
                max_err_late = max_err_late.max((e.angle_dot[j] - truth.rates[j]).abs());
                max_angle_err_late = max_angle_err_late.max((e.angles[j] - truth.angles[j]).abs());
            }
        }
        let u = truth.input(t);
        est.propagate(u);
        truth.step(u, DT);
    }
    // Inside the boundary layer the linearised observer is Hurwitz only for
    // |E| > k3 delta/(k1 k2) ~ 0.26 delta, so the Euler-discretised SMO settles
    // into a small limit cycle (about 0.27 delta in angle, ~0.02 rad/s in rate
    // at the defaults) instead of converging exactly.
    assert!(max_err_late < 3e-2, "rate error after 1 s: {max_err_late}");
    assert!(
        max_angle_err_late < 1e-3,
        "angle error after 1 s: {max_angle_err_late}"
    );
}

#[test]
fn smo_tracks_unmodelled_sinusoid() {
    // phi = 0.3 sin 2t etc. under hover input: the model term (couplings only)
    // misses most of the acceleration, which w must absorb (|accel'| <= 2.4 < L).
    let p = QuadParams::default();
    let mut est = Estimator::new(EstimatorKind::Smo, &EstimatorConfig::default(), &p, DT);
    let ang = |t: f64| [0.3 * (2.0 * t).sin(), 0.2 * (1.5 * t).cos(), 0.1 * t.sin()];
    let rate = |t: f64| [0.6 * (2.0 * t).cos(), -0.3 * (1.5 * t).sin(), 0.1 * t.cos()];
    let mut max_err = 0.0f64;
    for k in 0..4000 {
        let t = k as f64 * DT;
        let e = est.correct(&Measurement {
            angles: ang(t),
            ..Measurement::default()
        });
        if t >= 1.0 {
            let r = rate(t);
            for j in 0..3 {
                max_err = max_err.max((e.angle_dot[j] - r[j]).abs());
            }
        }
        est.propagate(hover_u(&p));
    }
    assert!(max_err < 2e-2, "angle_dot error after 1 s: {max_err}");
}

#[test]
fn fd_rates_match_derivative() {
    let p = QuadParams::default();
    let mut est = Estimator::new(EstimatorKind::Fd, &EstimatorConfig::default(), &p, DT);
    for k in 0..2000 {
        let t = k as f64 * DT;
        let e = est.correct(&Measurement {
            angles: [0.3 * (2.0 * t).sin(), 0.1 * t, -0.2],
            gyro: [9.0; 3],
            ..Measurement::default()
        });
        if k == 0 {
            assert_eq!(e.rates, [0.0; 3]);
        } else {
            // Backward difference = derivative at the mid-point to O(dt^2).
            let tm = t - 0.5 * DT;
            assert!(
                (e.rates[0] - 0.6 * (2.0 * tm).cos()).abs() < 1e-6,
                "{k}: {}",
                e.rates[0]
            );
            assert!((e.rates[1] - 0.1).abs() < 1e-9);
            assert_eq!(e.rates[2], 0.0);
        }
        assert_eq!(e.angle_dot, e.rates);
        assert_eq!(e.accel_corr, [0.0; 3]);
        est.propagate(hover_u(&p));
    }
}

#[test]
fn gyro_passes_through() {
    let p = QuadParams::default();
    let mut est = Estimator::new(EstimatorKind::Gyro, &EstimatorConfig::default(), &p, DT);
    let m = Measurement {
        angles: [0.1, 0.2, 0.3],
        gyro: [1.0, -2.0, 3.0],
        pos: [4.0, 5.0, 6.0],
        vel: [7.0, 8.0, 9.0],
    };
    let e = est.correct(&m);
    assert_eq!(e.angles, m.angles);
    assert_eq!(e.rates, m.gyro);
    assert_eq!(e.angle_dot, m.gyro);
    assert_eq!(e.accel_corr, [0.0; 3]);
    assert_eq!(e.pos, m.pos);
    assert_eq!(e.vel, m.vel);
}

#[test]
fn o1_correction_moves_estimate_toward_measurement() {
    let p = QuadParams::default();
    let mut est = Estimator::new(EstimatorKind::Smo, &EstimatorConfig::default(), &p, DT);
    let first = est.correct(&Measurement {
        pos: [1.0, 2.0, 3.0],
        ..Measurement::default()
    });
    assert_eq!(
        first.angles, [0.0; 3],
        "initialised to the first measurement"
    );
    assert_eq!(first.pos, [1.0, 2.0, 3.0]);
    est.propagate(hover_u(&p));
    let m = Measurement {
        angles: [0.01, -0.01, 0.0],
        ..Measurement::default()
    };
    let e = est.correct(&m);
    assert!(e.angle_dot[0] > 0.0 && e.angle_dot[1] < 0.0 && e.angle_dot[2] == 0.0);
    assert!(e.accel_corr[0] > 0.0 && e.accel_corr[1] < 0.0);
    est.propagate(hover_u(&p));
    let s = est.snapshot();
    for j in 0..2 {
        let before = (m.angles[j] - e.angles[j]).abs();
        let after = (m.angles[j] - s.angles[j]).abs();
        assert!(after < before, "axis {j}: |E| {before} -> {after}");
        assert!(
            s.rates[j].signum() == m.angles[j].signum(),
            "rate moves toward the measurement"
        );
        assert!(s.w[j].signum() == m.angles[j].signum());
    }
}

#[test]
fn smo_settles_to_a_constant_measurement() {
    let p = QuadParams::default();
    let mut est = Estimator::new(EstimatorKind::Smo, &EstimatorConfig::default(), &p, DT);
    est.correct(&Measurement::default());
    est.propagate(hover_u(&p));
    let m = Measurement {
        angles: [0.3, -0.2, 0.1],
        ..Measurement::default()
    };
    let mut e = Estimate::default();
    for _ in 0..5000 {
        e = est.correct(&m);
        est.propagate(hover_u(&p));
    }
    for j in 0..3 {
        // Limit cycle of amplitude ~0.27 delta (see above), well inside delta.
        assert!((e.angles[j] - m.angles[j]).abs() < 0.5e-3, "{:?}", e.angles);
        assert!(e.rates[j].abs() < 3e-2, "{:?}", e.rates);
    }
}

#[test]
fn snapshot_restore_resumes_bit_for_bit() {
    let p = QuadParams::default();
    for kind in [EstimatorKind::Smo, EstimatorKind::Fd, EstimatorKind::Gyro] {
        let mut a = Estimator::new(kind, &EstimatorConfig::default(), &p, DT);
        let meas = |k: usize| {
            let t = k as f64 * DT;
            Measurement {
                angles: [0.3 * (2.0 * t).sin(), 0.1 * t.cos(), 0.05 * t],
                gyro: [t, -t, 0.5 * t],
                ..Measurement::default()
            }
        };
        let u = |k: usize| [1e-3 * (k as f64 * 0.01).sin(), 0.0, 1e-4, 2.3];
        for k in 0..500 {
            a.correct(&meas(k));
            a.propagate(u(k));
        }
        let mut b = Estimator::new(kind, &EstimatorConfig::default(), &p, DT);
        b.restore(a.snapshot());
        for k in 500..1000 {
            let ea = a.correct(&meas(k));
            let eb = b.correct(&meas(k));
            assert_eq!(ea, eb, "{kind:?} tick {k}");
            a.propagate(u(k));
            b.propagate(u(k));
        }
        assert_eq!(a.snapshot(), b.snapshot());
    }
}

#[test]
fn levant_gains_and_overrides() {
    let c = SmoConfig::default();
    let [k1, k2, k3] = c.gains();
    assert!((k1 - 2.0 * 50f64.powf(1.0 / 3.0)).abs() < 1e-12);
    assert!((k2 - 2.12 * 50f64.powf(2.0 / 3.0)).abs() < 1e-12);
    assert!((k3 - 55.0).abs() < 1e-12);
    let c = SmoConfig {
        k2: Some(7.0),
        ..SmoConfig::default()
    };
    assert_eq!(c.gains()[1], 7.0);
    assert_eq!(c.gains()[0], k1);
}

#[test]
fn config_serde_and_validation() {
    let cfg: EstimatorConfig = toml::from_str("[smo]\nl = 80.0\n").unwrap();
    assert_eq!(cfg.smo.l, 80.0);
    assert_eq!(cfg.smo.delta_rad, 1e-3);
    assert!(
        toml::from_str::<EstimatorConfig>("[smo]\nL = 80.0\n").is_err(),
        "unknown field refused"
    );
    let empty: EstimatorConfig = toml::from_str("").unwrap();
    assert_eq!(empty, EstimatorConfig::default());
    let back: EstimatorConfig = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);

    #[derive(serde::Deserialize)]
    struct K {
        kind: EstimatorKind,
    }
    assert_eq!(
        toml::from_str::<K>("kind = \"smo\"").unwrap().kind,
        EstimatorKind::Smo
    );
    assert_eq!(
        toml::from_str::<K>("kind = \"fd\"").unwrap().kind,
        EstimatorKind::Fd
    );
    assert_eq!(
        toml::from_str::<K>("kind = \"gyro\"").unwrap().kind,
        EstimatorKind::Gyro
    );

    assert!(EstimatorConfig::default().validate().is_ok());
    let mut bad = EstimatorConfig::default();
    bad.smo.delta_rad = 0.0;
    assert_eq!(bad.validate().unwrap_err().field, "smo.delta_rad");
    bad = EstimatorConfig::default();
    bad.smo.k3 = Some(f64::NAN);
    assert_eq!(bad.validate().unwrap_err().field, "smo.k3");
}

#[test]
fn step_path_survives_non_finite_input() {
    let p = QuadParams::default();
    let mut est = Estimator::new(EstimatorKind::Smo, &EstimatorConfig::default(), &p, DT);
    est.correct(&Measurement {
        angles: [f64::NAN, f64::INFINITY, 0.0],
        ..Measurement::default()
    });
    est.propagate([f64::NAN; 4]);
    let _ = est.correct(&Measurement::default());
}

#[test]
fn smaller_boundary_layer_shrinks_residual_rate_error() {
    // Documents the limit cycle: its size scales with delta_rad.
    let p = QuadParams::default();
    let run = |delta: f64| {
        let cfg = EstimatorConfig {
            smo: SmoConfig {
                delta_rad: delta,
                ..SmoConfig::default()
            },
        };
        let mut truth = Truth {
            c: p.coeffs(),
            p,
            angles: [0.1, -0.05, 0.2],
            rates: [0.5, -0.3, 0.2],
        };
        let mut est = Estimator::new(EstimatorKind::Smo, &cfg, &p, DT);
        let mut mx = 0.0f64;
        for k in 0..3000 {
            let t = k as f64 * DT;
            let e = est.correct(&Measurement {
                angles: truth.angles,
                ..Measurement::default()
            });
            if t >= 1.0 {
                for j in 0..3 {
                    mx = mx.max((e.rates[j] - truth.rates[j]).abs());
                }
            }
            let u = truth.input(t);
            est.propagate(u);
            truth.step(u, DT);
        }
        mx
    };
    let (big, small) = (run(1e-3), run(1e-5));
    assert!(small < 0.2 * big && small < 3e-3, "{big} vs {small}");
}

#[test]
fn linear_inner_corrections_are_linear_inside_and_continuous_at_the_edge() {
    // docs/decisions.md O3.
    let k = SmoConfig::default().gains();
    let d = 1e-3;
    let lin = |e| smo_corrections_with(e, k, d, SmoInner::Linear);
    let pow = |e| smo_corrections_with(e, k, d, SmoInner::Power);
    // Outside the layer both are the power law.
    assert_eq!(lin(3e-3), pow(3e-3));
    assert_eq!(pow(-0.2), smo_corrections(-0.2, k, d));
    // Linear inside: half the error, half the correction.
    let (a1, b1, c1) = lin(4e-4);
    let (a2, b2, c2) = lin(2e-4);
    assert!((a1 - 2.0 * a2).abs() < 1e-12 && (b1 - 2.0 * b2).abs() < 1e-12);
    assert!((c1 - 2.0 * c2).abs() < 1e-12);
    // Continuous at |E| = delta (from inside against the power law at the edge).
    let inside = lin(d * (1.0 - 1e-12));
    let edge = pow(d);
    assert!((inside.0 - edge.0).abs() < 1e-9 && (inside.1 - edge.1).abs() < 1e-9);
    // Inside the layer the power law is smaller: it vanishes faster than linearly.
    assert!(pow(1e-4).0 < lin(1e-4).0 && pow(1e-4).1 < lin(1e-4).1);
}

#[test]
fn inner_is_read_from_toml_and_written_only_when_linear() {
    let cfg: EstimatorConfig = toml::from_str("[smo]\ninner = \"linear\"\n").unwrap();
    assert_eq!(cfg.smo.inner, SmoInner::Linear);
    assert!(toml::to_string(&cfg).unwrap().contains("inner"));
    assert!(!toml::to_string(&EstimatorConfig::default())
        .unwrap()
        .contains("inner"));
    assert!(toml::from_str::<EstimatorConfig>("[smo]\ninner = \"cubic\"\n").is_err());
}
