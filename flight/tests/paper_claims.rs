//! The paper's claims (docs/decisions.md PC1, PC2) asserted as numbers, on the
//! in-process flight. Each test states the claim it checks.

use quad_flight::config::{self, parse_set, FlightConfig, Overrides, Scenario};
use quad_flight::flight;
use quad_flight::metrics::{self, Metrics};

fn cfg(scenario: Scenario, sets: &[&str]) -> FlightConfig {
    let o = Overrides {
        scenario: Some(scenario),
        config_file: None,
        sets: sets.iter().map(|s| parse_set(s).expect("set")).collect(),
    };
    config::load(&o).expect("valid test config")
}

fn fly(c: &FlightConfig) -> (Vec<flight::Row>, Option<flight::FlightError>, Metrics) {
    let (rows, err) = flight::run(c);
    let m = metrics::compute(&rows, c.dt_s);
    (rows, err, m)
}

fn settle(m: &Metrics) -> f64 {
    let s = |v: Option<f64>| v.unwrap_or(f64::INFINITY);
    s(m.phi.settling_time_s).max(s(m.theta.settling_time_s))
}

/// Paper Fig 5: from the 17 deg tilt NSMC+SMO reaches the 2 % band clearly
/// sooner than conventional SMC (with finite-difference rates), with and without noise.
#[test]
fn scenario_a_nsmc_settles_sooner_than_smc() {
    for noise in [true, false] {
        let extra: &[&str] = if noise {
            &[]
        } else {
            &["plant.noise.enabled=false"]
        };
        let mut n = vec!["controller=nsmc"];
        n.extend_from_slice(extra);
        let mut s = vec!["controller=smc"];
        s.extend_from_slice(extra);
        let (_, en, mn) = fly(&cfg(Scenario::A, &n));
        let (_, es, ms) = fly(&cfg(Scenario::A, &s));
        assert!(en.is_none() && es.is_none(), "both flights complete");
        let (tn, ts) = (settle(&mn), settle(&ms));
        println!("noise {noise}: nsmc+smo settles in {tn:.3} s, smc+fd in {ts:.3} s");
        assert!(tn.is_finite(), "NSMC+SMO settles (noise {noise})");
        assert!(
            tn < 0.8 * ts,
            "NSMC+SMO ({tn:.3} s) clearly sooner than SMC ({ts:.3} s), noise {noise}"
        );
    }
}

/// Paper Figs 6-8: along B, NSMC+SMO tracks with a lower RMS error and far
/// less chattering than conventional SMC with finite-difference rates.
#[test]
fn scenario_b_nsmc_tracks_better_and_chatters_less() {
    let (_, en, mn) = fly(&cfg(Scenario::B, &["controller=nsmc"]));
    let (_, es, ms) = fly(&cfg(Scenario::B, &["controller=smc", "observer=fd"]));
    assert!(en.is_none() && es.is_none(), "both flights complete");
    let rms = |m: &Metrics| {
        (m.x.rms_error.powi(2) + m.y.rms_error.powi(2) + m.z.rms_error.powi(2)).sqrt()
    };
    let tv = |m: &Metrics| m.chattering_per_s[0] + m.chattering_per_s[1];
    println!(
        "rms nsmc {:.4} m smc {:.4} m; tv(u1+u2) nsmc {:.3} smc {:.3}",
        rms(&mn),
        rms(&ms),
        tv(&mn),
        tv(&ms)
    );
    assert!(
        rms(&mn) < rms(&ms),
        "NSMC+SMO RMS {:.4} m < SMC+FD {:.4} m",
        rms(&mn),
        rms(&ms)
    );
    assert!(
        tv(&mn) < 0.2 * tv(&ms),
        "NSMC+SMO chatters far less: {:.3} vs {:.3} N/s",
        tv(&mn),
        tv(&ms)
    );
}

/// docs/decisions.md S1: the printed eq (12) surface,
/// `sighat = p + q [gamma(a sin(theta_s) sigma) - 1/2]`, is only locally
/// stable. From 17 deg it drifts away from level, to about 27 deg by the end
/// of scenario A, where the eq (11) surface settles; from 35 deg it diverges.
#[test]
fn paper_literal_surface_fails() {
    let (rows, _, _) = fly(&cfg(
        Scenario::A,
        &[
            "control.nsmc.surface=paper_eq12",
            "plant.noise.enabled=false",
        ],
    ));
    let (_, _, good) = fly(&cfg(Scenario::A, &["plant.noise.enabled=false"]));
    let final_deg = |rows: &[flight::Row], i: usize| {
        rows.last()
            .map_or(f64::NAN, |r| r.truth[i].to_degrees().abs())
    };
    let (phi_deg, theta_deg) = (final_deg(&rows, 0), final_deg(&rows, 2));
    println!(
        "from 17 deg: eq12 ends at phi {phi_deg:.2} deg, theta {theta_deg:.2} deg after {} ticks; eq11 settles {:?}",
        rows.len(),
        good.phi.settling_time_s
    );
    assert_eq!(rows.len(), 5000, "the eq (12) flight completes scenario A");
    for (name, d) in [("phi", phi_deg), ("theta", theta_deg)] {
        assert!(
            (25.0..29.0).contains(&d),
            "eq (12) from 17 deg drifts to about 27 deg (docs/decisions.md S1): {name} ends at {d:.2} deg"
        );
    }
    assert!(
        good.phi.settling_time_s.is_some_and(|t| t < 2.5),
        "the eq (11) surface settles"
    );

    let deg35 = 35f64.to_radians();
    let x0 = format!(
        "plant.initial_state=[{deg35:?},0.0,{deg35:?},0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0]"
    );
    let (rows, err, _) = fly(&cfg(
        Scenario::A,
        &[
            "control.nsmc.surface=paper_eq12",
            "plant.noise.enabled=false",
            &x0,
        ],
    ));
    let last = rows
        .last()
        .map(|r| r.truth[0].abs())
        .unwrap_or(f64::INFINITY);
    println!(
        "eq12 from 35 deg: |phi| after 5 s = {:.1} deg",
        last.to_degrees()
    );
    assert!(
        err.is_some() || last > 1.0,
        "eq (12) from 35 deg diverges (err {err:?}, last |phi| {last})"
    );
    let (rows, err, _) = fly(&cfg(Scenario::A, &["plant.noise.enabled=false", &x0]));
    assert!(
        err.is_none() && rows.last().is_some_and(|r| r.truth[0].abs() < 0.01),
        "eq (11) levels out from 35 deg"
    );
}

/// docs/decisions.md P3: with the literal `Jr = 1.4193` every controller diverges
/// within a few ticks; with the corrected one they all fly.
#[test]
fn paper_literal_rotor_inertia_diverges() {
    for c in ["nsmc", "smc", "pid"] {
        let ctl = format!("controller={c}");
        let (rows, err, _) = fly(&cfg(
            Scenario::A,
            &[&ctl, "plant.params.paper_literal_jr=true"],
        ));
        let blew_up = err.is_some()
            || rows
                .iter()
                .any(|r| r.truth[1].abs() > 100.0 || r.truth[3].abs() > 100.0);
        let (_, _, lm) = fly(&cfg(
            Scenario::A,
            &[&ctl, "plant.params.paper_literal_jr=true"],
        ));
        println!(
            "{c} literal Jr: stopped {:?} after {} ticks, final phi error {:.3}",
            err.as_ref().map(|e| e.to_string()),
            rows.len(),
            lm.phi.final_error
        );
        // "Does not level out": the corrected Jr ends within 0.001 rad on every seed
        // 1-30; the literal one 0.03-0.18 rad, depending on the noise realisation
        // (docs/decisions.md P3), so 0.1 rad failed on a third of the seeds.
        assert!(
            blew_up || lm.phi.final_error > 0.02,
            "{c} with literal Jr should fail (diverge, or not level out)"
        );
        let (_, err, m) = fly(&cfg(Scenario::A, &[&ctl]));
        assert!(err.is_none(), "{c} flies with the corrected Jr: {err:?}");
        assert!(
            m.phi.final_error < 0.05,
            "{c} levels out with the corrected Jr"
        );
    }
}

/// Same config and seed: identical rows; another seed: different rows.
#[test]
fn in_process_flight_is_deterministic() {
    let a = flight::run(&cfg(Scenario::A, &["seed=11"])).0;
    let b = flight::run(&cfg(Scenario::A, &["seed=11"])).0;
    let c = flight::run(&cfg(Scenario::A, &["seed=12"])).0;
    assert_eq!(a, b);
    assert_ne!(a, c);
}
