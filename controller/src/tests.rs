#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
use super::*;

const DT: f64 = 1e-3;

/// Small deterministic generator in [-1, 1) (no dev-dependency needed).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn reach(g: &ChannelGains, s: f64) -> f64 {
    -g.mu_a * sat(s / g.beta) - g.mu_b * s
}

#[test]
fn law_realises_the_reaching_law() {
    let mut rng = Lcg(7);
    let gain_sets = [
        ChannelGains::attitude_default(),
        ChannelGains::x_default(),
        ChannelGains::y_default(),
        ChannelGains {
            q: 0.0,
            ..ChannelGains::attitude_default()
        },
        ChannelGains {
            lambda: 0.7,
            q: 3.0,
            a: 1.5,
            ..ChannelGains::attitude_default()
        },
    ];
    for surface in [Surface::Eq11, Surface::PaperEq12] {
        for g in &gain_sets {
            for _ in 0..200 {
                let e1 = 0.8 * rng.next();
                let e2 = 1.5 * rng.next();
                // v1 is the controller's e1'; use a value different from e2 too.
                let v1 = e2 + 0.3 * rng.next();
                let (cmd, s0) = sliding_law(g, surface, e1, e2, v1);
                let h = 1e-6;
                let (_, sp) = sliding_law(g, surface, e1 + h * v1, e2 + h * cmd, v1);
                let (_, sm) = sliding_law(g, surface, e1 - h * v1, e2 - h * cmd, v1);
                let fd = (sp - sm) / (2.0 * h);
                let want = reach(g, s0);
                // sat has a kink at |s| = beta; skip states within the FD stencil of it.
                if ((s0 / g.beta).abs() - 1.0).abs() < 1e-3 {
                    continue;
                }
                assert!(
                    (fd - want).abs() < 1e-6 * (1.0 + want.abs()),
                    "{surface:?} {g:?} e1={e1} e2={e2}: sighat' = {fd}, reaching law {want}"
                );
            }
        }
    }
}

#[test]
fn sighat_matches_the_surfaces() {
    let g = ChannelGains::attitude_default();
    let (e1, e2) = (0.3, -0.2);
    let cs = (1.0f64 / g.lambda).atan().cos();
    let sigma = e2 + g.lambda * e1;
    let p = e2 - e1 / g.lambda;
    let (_, s11) = sliding_law(&g, Surface::Eq11, e1, e2, e2);
    assert!((s11 - (sigma - g.q * cs / 2.0 * (g.a * p / 2.0).tanh())).abs() < 1e-15);
    let (_, s12) = sliding_law(&g, Surface::PaperEq12, e1, e2, e2);
    // Eq (12) as printed: p + q [gamma(a sin(theta_s) sigma) - 1/2], gamma logistic.
    let ss = (1.0f64 / g.lambda).atan().sin();
    let gamma = |s: f64| 1.0 / (1.0 + (-s).exp());
    assert!((s12 - (p + g.q * (gamma(g.a * ss * sigma) - 0.5))).abs() < 1e-15);
    assert!((g.k() - 0.5 * 4.0 * cs / 4.0).abs() < 1e-15);
    assert!(
        (g.k() - 0.447).abs() < 1e-3,
        "docs/decisions.md G1 quotes k = 0.447"
    );
    assert!(
        (ChannelGains::x_default().k() - 0.144).abs() < 1e-3,
        "docs/decisions.md G1 quotes k = 0.144"
    );
}

#[test]
fn eq20_inverts_eq4() {
    let mut rng = Lcg(42);
    let lim = 29.9f64.to_radians();
    let sin30 = 30f64.to_radians().sin();
    for _ in 0..10_000 {
        let phi = lim * rng.next();
        let theta = lim * rng.next();
        let psi = std::f64::consts::PI * rng.next();
        let ux = phi.cos() * theta.sin() * psi.cos() + phi.sin() * psi.sin();
        let uy = phi.cos() * theta.sin() * psi.sin() - phi.sin() * psi.cos();
        let [pd, td] = desired_angles(ux, uy, psi, sin30);
        assert!(
            (pd - phi).abs() < 1e-12 && (td - theta).abs() < 1e-12,
            "{phi} {theta} {psi}: {pd} {td}"
        );
    }
    // Clipping: both commands stay within +-30 deg.
    let [pd, td] = desired_angles(5.0, -5.0, 0.3, sin30);
    assert!(
        (pd.abs() - 30f64.to_radians()).abs() < 1e-12
            && (td.abs() - 30f64.to_radians()).abs() < 1e-12
    );
}

fn estimates(n: usize) -> Vec<(Estimate, Reference)> {
    let mut rng = Lcg(3);
    (0..n)
        .map(|_| {
            let mut e = Estimate::default();
            let mut r = Reference::default();
            for i in 0..3 {
                e.angles[i] = 0.4 * rng.next();
                e.rates[i] = rng.next();
                e.angle_dot[i] = e.rates[i] + 0.1 * rng.next();
                e.accel_corr[i] = 0.5 * rng.next();
                e.pos[i] = 3.0 * rng.next();
                e.vel[i] = rng.next();
                r.pos[i] = 3.0 * rng.next();
                r.vel[i] = 0.5 * rng.next();
                r.acc[i] = 0.2 * rng.next();
            }
            (e, r)
        })
        .collect()
}

#[test]
fn nsmc_with_q0_equals_smc_exactly() {
    let p = QuadParams::default();
    let mut cfg = ControllerConfig::default();
    for g in [
        &mut cfg.nsmc.phi,
        &mut cfg.nsmc.theta,
        &mut cfg.nsmc.psi,
        &mut cfg.nsmc.z,
        &mut cfg.nsmc.x,
        &mut cfg.nsmc.y,
    ] {
        g.q = 0.0;
    }
    let mut nsmc = Controller::new(ControllerKind::Nsmc, &cfg, &p, DT);
    let mut smc = Controller::new(ControllerKind::Smc, &ControllerConfig::default(), &p, DT);
    let mut nsmc_default =
        Controller::new(ControllerKind::Nsmc, &ControllerConfig::default(), &p, DT);
    let mut differs = false;
    for (e, r) in estimates(500) {
        let a = nsmc.step(&e, &r);
        let b = smc.step(&e, &r);
        assert_eq!(a, b);
        differs |= nsmc_default.step(&e, &r) != a;
    }
    assert_eq!(nsmc.snapshot(), smc.snapshot());
    assert!(differs, "q > 0 must change the law");
}

#[test]
fn unstable_surface_is_rejected_naming_the_channel() {
    assert!(ControllerConfig::default().validate().is_ok());
    let mut cfg = ControllerConfig::default();
    cfg.nsmc.theta.a = 10.0; // k = 0.5 * 10 * cos(atan(0.5)) / 4 = 1.118
    let e = cfg.validate().unwrap_err();
    assert_eq!(e.field, "nsmc.theta.q");
    assert!(
        e.reason.contains("= 1.1180") && e.reason.contains("S2"),
        "{}",
        e.reason
    );
    // Exactly k = 1 is rejected too.
    let mut cfg = ControllerConfig::default();
    let cs = (1.0f64 / 0.3).atan().cos();
    cfg.nsmc.y.q = 4.0 / (cfg.nsmc.y.a * cs);
    cfg.nsmc.y.q += 1e-12;
    assert_eq!(cfg.validate().unwrap_err().field, "nsmc.y.q");

    let mut cfg = ControllerConfig::default();
    cfg.nsmc.x.lambda = 0.0;
    assert_eq!(cfg.validate().unwrap_err().field, "nsmc.x.lambda");
    let mut cfg = ControllerConfig::default();
    cfg.nsmc.psi.beta = -1.0;
    assert_eq!(cfg.validate().unwrap_err().field, "nsmc.psi.beta");
    let mut cfg = ControllerConfig::default();
    cfg.nsmc.z.mu_b = -1.0;
    assert_eq!(cfg.validate().unwrap_err().field, "nsmc.z.mu_b");
    let mut cfg = ControllerConfig::default();
    cfg.nsmc.phi.a = 0.0;
    assert_eq!(cfg.validate().unwrap_err().field, "nsmc.phi.a");
    let mut cfg = ControllerConfig::default();
    cfg.nsmc.tilt_limit_deg = 95.0;
    assert_eq!(cfg.validate().unwrap_err().field, "nsmc.tilt_limit_deg");
    let mut cfg = ControllerConfig::default();
    cfg.pid.rate_i[2] = f64::NAN;
    assert_eq!(cfg.validate().unwrap_err().field, "pid.rate_i[2]");
    let mut cfg = ControllerConfig::default();
    cfg.pid.vel_i_limit_mps2 = Some([1.0, -1.0, 1.0]);
    assert_eq!(cfg.validate().unwrap_err().field, "pid.vel_i_limit_mps2[1]");
}

/// `e'' = e2'_cmd` integrated by explicit Euler at 1 ms; returns the final `e1`.
fn double_integrator(g: &ChannelGains, surface: Surface, e1: f64, seconds: f64) -> f64 {
    let (mut e1, mut e2) = (e1, 0.0);
    for _ in 0..(seconds / DT) as usize {
        let (cmd, _) = sliding_law(g, surface, e1, e2, e2);
        e1 += DT * e2;
        e2 += DT * cmd;
        if !e1.is_finite() || e1.abs() > 1e6 {
            break;
        }
    }
    e1
}

#[test]
fn eq11_converges_and_paper_eq12_diverges_on_a_double_integrator() {
    let g = ChannelGains::attitude_default();
    for e0 in [0.6, -0.6, 0.3, 1.5] {
        let e = double_integrator(&g, Surface::Eq11, e0, 10.0);
        assert!(e.abs() < 1e-4, "eq11 from {e0}: {e}");
    }
    // Beyond |e| > q lambda / 2 = 0.5 rad the printed surface diverges.
    for e0 in [0.6, -0.6] {
        let e = double_integrator(&g, Surface::PaperEq12, e0, 10.0);
        assert!(
            !(e.abs() < 5.0),
            "paper eq12 from {e0} should diverge, ended at {e}"
        );
    }
    // With q = 0 the printed surface slides on e' = e/lambda: unstable from any error.
    let g0 = ChannelGains { q: 0.0, ..g };
    assert!(!(double_integrator(&g0, Surface::PaperEq12, 0.01, 20.0).abs() < 5.0));
    assert!(double_integrator(&g0, Surface::Eq11, 0.6, 10.0).abs() < 1e-4);
    // Position gains are slow but converge.
    let e = double_integrator(&ChannelGains::x_default(), Surface::Eq11, 4.0, 60.0);
    assert!(e.abs() < 0.05, "x channel from 4 m: {e}");
}

#[test]
fn min_jerk_passes_through_waypoints_at_rest() {
    let wps = vec![
        [3.0, 3.0, 0.0],
        [5.0, 3.0, 1.25],
        [5.0, 5.0, 2.5],
        [7.0, 5.0, 3.75],
        [7.0, 7.0, 5.0],
    ];
    let tr = Trajectory::MinJerk {
        waypoints: wps.clone(),
        start_s: 1.0,
        segment_s: 8.0,
    };
    tr.validate().unwrap();
    assert_eq!(tr.end_s(), 33.0);
    for (k, w) in wps.iter().enumerate() {
        let t = 1.0 + 8.0 * k as f64;
        for dt in [-1e-9, 0.0, 1e-9] {
            let r = tr.eval(t + dt);
            for i in 0..3 {
                assert!(
                    (r.pos[i] - w[i]).abs() < 1e-8,
                    "t={t}: {:?} vs {w:?}",
                    r.pos
                );
                assert!(
                    r.vel[i].abs() < 1e-8 && r.acc[i].abs() < 1e-6,
                    "t={t}: {r:?}"
                );
            }
        }
    }
    assert_eq!(tr.eval(0.0).pos, wps[0]);
    assert_eq!(tr.eval(100.0).pos, wps[4]);
    assert_eq!(tr.eval(f64::NAN).pos, wps[0]);
    // Half way along segment 0: half the displacement, peak speed 15/8 * d / T.
    let r = tr.eval(5.0);
    assert!((r.pos[0] - 4.0).abs() < 1e-12 && (r.vel[0] - 1.875 * 2.0 / 8.0).abs() < 1e-12);
    // vel and acc are the derivatives of pos.
    let h = 1e-5;
    for t in [2.0, 7.3, 12.9, 20.0, 31.5] {
        let (a, b, c) = (tr.eval(t - h), tr.eval(t), tr.eval(t + h));
        for i in 0..3 {
            assert!(((c.pos[i] - a.pos[i]) / (2.0 * h) - b.vel[i]).abs() < 1e-7);
            assert!(((c.vel[i] - a.vel[i]) / (2.0 * h) - b.acc[i]).abs() < 1e-6);
        }
    }
    let single = Trajectory::MinJerk {
        waypoints: vec![[1.0, 2.0, 3.0]],
        start_s: 0.0,
        segment_s: 1.0,
    };
    assert_eq!(single.eval(5.0).pos, [1.0, 2.0, 3.0]);
}

#[test]
fn step_and_hold_references() {
    let s = Trajectory::Step {
        from: [3.0, 3.0, 0.0],
        to: [7.0, 7.0, 5.0],
        at_s: 0.0,
    };
    assert_eq!(s.eval(-0.1).pos, [3.0, 3.0, 0.0]);
    assert_eq!(s.eval(0.0).pos, [7.0, 7.0, 5.0]);
    assert_eq!(
        Trajectory::Hold {
            pos: [1.0, 2.0, 3.0]
        }
        .eval(9.0)
        .vel,
        [0.0; 3]
    );
}

#[test]
fn trajectory_validation_and_serde() {
    let tr: Trajectory = toml::from_str(
        "kind = \"min_jerk\"\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]\nstart_s = 1.0\nsegment_s = 8.0\n",
    )
    .unwrap();
    assert!(matches!(tr, Trajectory::MinJerk { ref waypoints, .. } if waypoints.len() == 2));
    let back: Trajectory = toml::from_str(&toml::to_string(&tr).unwrap()).unwrap();
    assert_eq!(back, tr);
    let h: Trajectory = toml::from_str("kind = \"hold\"\npos = [1.0, 2.0, 3.0]\n").unwrap();
    assert_eq!(
        h,
        Trajectory::Hold {
            pos: [1.0, 2.0, 3.0]
        }
    );
    let s: Trajectory = toml::from_str(
        "kind = \"step\"\nfrom = [0.0, 0.0, 0.0]\nto = [1.0, 0.0, 0.0]\nat_s = 2.0\n",
    )
    .unwrap();
    assert!(matches!(s, Trajectory::Step { at_s, .. } if at_s == 2.0));
    assert!(
        toml::from_str::<Trajectory>("kind = \"hold\"\npos = [1.0, 2.0, 3.0]\nextra = 1\n")
            .is_err()
    );

    let bad = Trajectory::MinJerk {
        waypoints: vec![],
        start_s: 0.0,
        segment_s: 1.0,
    };
    assert_eq!(bad.validate().unwrap_err().field, "waypoints");
    assert_eq!(bad.eval(1.0), Reference::default());
    let bad = Trajectory::MinJerk {
        waypoints: vec![[0.0; 3]],
        start_s: 0.0,
        segment_s: 0.0,
    };
    assert_eq!(bad.validate().unwrap_err().field, "segment_s");
    let bad = Trajectory::MinJerk {
        waypoints: vec![[0.0; 3], [0.0, f64::INFINITY, 0.0]],
        start_s: 0.0,
        segment_s: 1.0,
    };
    assert_eq!(bad.validate().unwrap_err().field, "waypoints[1][1]");
    let bad = Trajectory::Step {
        from: [0.0; 3],
        to: [0.0; 3],
        at_s: f64::NAN,
    };
    assert_eq!(bad.validate().unwrap_err().field, "at_s");
}

#[test]
fn controller_config_serde() {
    let cfg: ControllerConfig = toml::from_str(
        "[nsmc]\nsurface = \"paper_eq12\"\n[nsmc.x]\nq = 1.0\n[pid]\nrate_p = [1.0, 2.0, 3.0]\n",
    )
    .unwrap();
    assert_eq!(cfg.nsmc.surface, Surface::PaperEq12);
    // Partial channel tables keep that channel's own defaults.
    assert_eq!(
        cfg.nsmc.x,
        ChannelGains {
            q: 1.0,
            ..ChannelGains::x_default()
        }
    );
    assert_eq!(cfg.nsmc.y, ChannelGains::y_default());
    assert_eq!(cfg.pid.rate_p, [1.0, 2.0, 3.0]);
    assert_eq!(cfg.pid.vel_p, PidConfig::default().vel_p);
    let empty: ControllerConfig = toml::from_str("").unwrap();
    assert_eq!(empty, ControllerConfig::default());
    let back: ControllerConfig = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);
    for bad in [
        "[nsmc.x]\nqq = 1.0\n",
        "[nsmc]\nfoo = 1\n",
        "[pid]\nfoo = 1\n",
        "bar = 2\n",
        "[nsmc]\nsurface = \"eq12\"\n",
    ] {
        assert!(toml::from_str::<ControllerConfig>(bad).is_err(), "{bad}");
    }
    let g: ChannelGains = toml::from_str("q = 0.1\n").unwrap();
    assert_eq!(
        g,
        ChannelGains {
            q: 0.1,
            ..ChannelGains::default()
        }
    );

    #[derive(serde::Deserialize)]
    struct K {
        kind: ControllerKind,
    }
    for (s, k) in [
        ("nsmc", ControllerKind::Nsmc),
        ("smc", ControllerKind::Smc),
        ("pid", ControllerKind::Pid),
    ] {
        assert_eq!(
            toml::from_str::<K>(&format!("kind = \"{s}\""))
                .unwrap()
                .kind,
            k
        );
    }
}

#[test]
fn snapshot_restore_resumes_bit_for_bit() {
    let p = QuadParams::default();
    let seq = estimates(400);
    for kind in [
        ControllerKind::Nsmc,
        ControllerKind::Smc,
        ControllerKind::Pid,
    ] {
        let cfg = ControllerConfig::default();
        let mut a = Controller::new(kind, &cfg, &p, DT);
        for (e, r) in &seq[..200] {
            a.step(e, r);
        }
        let mut b = Controller::new(kind, &cfg, &p, DT);
        b.restore(a.snapshot());
        for (e, r) in &seq[200..] {
            assert_eq!(a.step(e, r), b.step(e, r), "{kind:?}");
        }
    }
}

#[test]
fn attitude_law_uses_the_previous_omega_and_observer_terms() {
    let p = QuadParams::default();
    let c = p.coeffs();
    let mut ctl = Controller::new(ControllerKind::Nsmc, &ControllerConfig::default(), &p, DT);
    let e = Estimate {
        angles: [0.1, -0.1, 0.05],
        rates: [0.3, -0.2, 0.1],
        angle_dot: [0.31, -0.21, 0.12],
        accel_corr: [0.5, -0.4, 0.3],
        ..Estimate::default()
    };
    let r = Reference::default();
    let first = ctl.step(&e, &r);
    assert_eq!(ctl.snapshot().prev_u, first.u);
    let omega = quad_common::mixing::residual_omega(first.u, &p);
    assert_eq!(ctl.snapshot().prev_omega, omega);
    let second = ctl.step(&e, &r);
    // Recompute u1 by hand with Omega of the first command.
    let g = ChannelGains::attitude_default();
    let (a0, _) = sliding_law(
        &g,
        Surface::Eq11,
        e.angles[0] - second.angle_ref[0],
        e.rates[0],
        e.angle_dot[0],
    );
    let u1 =
        (a0 - c.c1 * e.rates[1] * e.rates[2] - c.s_r * c.c2 * e.rates[1] * omega - e.accel_corr[0])
            / c.c6;
    assert_eq!(second.u[0], u1);
    let (a2, _) = sliding_law(&g, Surface::Eq11, e.angles[2], e.rates[2], e.angle_dot[2]);
    assert_eq!(
        second.u[2],
        (a2 - c.c5 * e.rates[0] * e.rates[1] - e.accel_corr[2]) / c.c8
    );
    // Applying u in the model gives the commanded angular acceleration plus accel_corr cancelled.
    let acc = c.angular_accel(e.rates, second.u, omega);
    assert!((acc[0] + e.accel_corr[0] - a0).abs() < 1e-12);
}

#[test]
fn thrust_is_clipped_and_tilt_limited() {
    let p = QuadParams::default();
    let mg = p.mass_kg * p.gravity_mps2;
    for kind in [ControllerKind::Nsmc, ControllerKind::Pid] {
        let mut ctl = Controller::new(kind, &ControllerConfig::default(), &p, DT);
        let far_below = Reference {
            pos: [1.0e4, -1.0e4, 100.0],
            ..Reference::default()
        };
        let cmd = ctl.step(&Estimate::default(), &far_below);
        assert!((cmd.u[3] - 3.0 * mg).abs() < 1e-12, "{kind:?}: {:?}", cmd.u);
        assert!((cmd.angle_ref[0].abs() - 30f64.to_radians()).abs() < 1e-9);
        assert!((cmd.angle_ref[1].abs() - 30f64.to_radians()).abs() < 1e-9);
        let mut ctl = Controller::new(kind, &ControllerConfig::default(), &p, DT);
        let far_above = Reference {
            pos: [0.0, 0.0, -100.0],
            ..Reference::default()
        };
        let cmd = ctl.step(&Estimate::default(), &far_above);
        assert_eq!(cmd.u[3], 0.0);
        assert_eq!(&cmd.angle_ref[..2], &[0.0, 0.0]);
        assert!(cmd.u.iter().all(|u| u.is_finite()));
    }
    // Hover at the reference: u4 = m g, no tilt.
    let mut ctl = Controller::new(ControllerKind::Nsmc, &ControllerConfig::default(), &p, DT);
    let cmd = ctl.step(&Estimate::default(), &Reference::default());
    assert!((cmd.u[3] - mg).abs() < 1e-12 && cmd.u[..3] == [0.0; 3]);
}

#[test]
fn non_finite_input_does_not_panic() {
    let p = QuadParams::default();
    let mut bad_cfg = ControllerConfig::default();
    bad_cfg.nsmc.tilt_limit_deg = -10.0;
    bad_cfg.pid.tilt_limit_deg = f64::NAN;
    for kind in [
        ControllerKind::Nsmc,
        ControllerKind::Smc,
        ControllerKind::Pid,
    ] {
        for cfg in [ControllerConfig::default(), bad_cfg] {
            let mut ctl = Controller::new(kind, &cfg, &p, DT);
            let e = Estimate {
                angles: [f64::NAN, f64::INFINITY, 0.0],
                ..Estimate::default()
            };
            ctl.step(
                &e,
                &Reference {
                    pos: [f64::NAN; 3],
                    ..Reference::default()
                },
            );
            ctl.step(&Estimate::default(), &Reference::default());
        }
    }
}

/// Built-in rigid-body model of eq (5) (no disturbance), explicit Euler at 1
/// ms, with perfect state feedback (`angle_dot = rates`, `accel_corr = 0`).
fn fly(kind: ControllerKind, x0: [f64; 12], tr: &Trajectory, seconds: f64) -> [f64; 12] {
    let p = QuadParams::default();
    let c = p.coeffs();
    let mut ctl = Controller::new(kind, &ControllerConfig::default(), &p, DT);
    let mut x = x0;
    for k in 0..(seconds / DT) as usize {
        let est = Estimate {
            angles: [x[0], x[2], x[4]],
            rates: [x[1], x[3], x[5]],
            angle_dot: [x[1], x[3], x[5]],
            accel_corr: [0.0; 3],
            pos: [x[8], x[10], x[6]],
            vel: [x[9], x[11], x[7]],
        };
        let u = ctl.step(&est, &tr.eval(k as f64 * DT)).u;
        let omega = quad_common::mixing::residual_omega(u, &p);
        let ang = c.angular_accel([x[1], x[3], x[5]], u, omega);
        let (phi, theta, psi) = (x[0], x[2], x[4]);
        let ux = phi.cos() * theta.sin() * psi.cos() + phi.sin() * psi.sin();
        let uy = phi.cos() * theta.sin() * psi.sin() - phi.sin() * psi.cos();
        let lin = [
            -c.g + phi.cos() * theta.cos() * u[3] / c.m,
            ux * u[3] / c.m,
            uy * u[3] / c.m,
        ];
        let d = [
            x[1], ang[0], x[3], ang[1], x[5], ang[2], x[7], lin[0], x[9], lin[1], x[11], lin[2],
        ];
        for i in 0..12 {
            x[i] += DT * d[i];
        }
    }
    x
}

#[test]
fn closed_loop_recovers_from_17_degree_tilt() {
    let tilt = 17f64.to_radians();
    let mut x0 = [0.0; 12];
    x0[0] = tilt;
    x0[2] = tilt;
    let hold = Trajectory::Hold { pos: [0.0; 3] };
    for kind in [
        ControllerKind::Nsmc,
        ControllerKind::Smc,
        ControllerKind::Pid,
    ] {
        let x = fly(kind, x0, &hold, 5.0);
        for i in [0, 1, 2, 3, 4, 5] {
            assert!(x[i].abs() < 2e-2, "{kind:?}: state {i} = {} ({x:?})", x[i]);
        }
        assert!(x[6].abs() < 0.1, "{kind:?}: z = {}", x[6]);
    }
}

#[test]
fn closed_loop_tracks_a_position_step() {
    let step = Trajectory::Step {
        from: [0.0; 3],
        to: [1.0, -1.0, 1.0],
        at_s: 0.0,
    };
    for kind in [ControllerKind::Nsmc, ControllerKind::Pid] {
        let x = fly(kind, [0.0; 12], &step, 40.0);
        assert!(
            (x[8] - 1.0).abs() < 0.05 && (x[10] + 1.0).abs() < 0.05 && (x[6] - 1.0).abs() < 0.02,
            "{kind:?}: {x:?}"
        );
    }
}
