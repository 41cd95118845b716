//! The spec parser: a good spec reads; each distribution takes its own
//! fields and refuses every other one, naming it; each refusal names its
//! field on one line.

use super::*;

const GOOD: &str = r#"
runs = 10
seed = 7
scenarios = ["A"]
set = { duration_s = 1.0 }
[[controllers]]
controller = "nsmc"
observer = "smo"
[[controllers]]
controller = "pid"
observer = "gyro"
[[params]]
name = "mass"
key = "plant.mismatch.mass"
dist = "uniform"
low = 0.7
high = 1.3
"#;

/// The spec head (no parameters) with one `[[params]]` entry of `body`.
fn with_param(body: &str) -> String {
    let head = &GOOD[..GOOD.find("[[params]]").expect("params")];
    format!("{head}[[params]]\nname = \"p\"\nkey = \"plant.mismatch.mass\"\n{body}\n")
}

fn spec(text: &str) -> Result<Spec, SpecError> {
    Spec::from_table(text.parse().expect("toml"))
}

/// The error of `text`, which must be one line naming `field`.
fn refusal(text: &str, field: &str) -> String {
    let e = spec(text)
        .expect_err(&format!("refused: {text}"))
        .to_string();
    assert!(
        e.contains(&format!("`{field}`")),
        "`{e}` should name `{field}`"
    );
    assert!(!e.contains('\n'), "one line: {e}");
    e
}

#[test]
fn a_good_spec_reads() {
    let s = spec(GOOD).expect("good");
    assert_eq!(s.variants[1].name, "pid-gyro");
    assert_eq!(s.sets, vec![("duration_s".to_string(), "1.0".to_string())]);
    assert_eq!(s.hash(), spec(GOOD).expect("good").hash());
    assert_ne!(
        s.hash(),
        spec(&GOOD.replace("seed = 7", "seed = 8"))
            .expect("ok")
            .hash()
    );
}

#[test]
fn bad_specs_name_the_field() {
    let cases = [
        ("runs = 10", "runs = 0", "runs"),
        ("high = 1.3", "high = 0.5", "params[0].high"),
        ("dist = \"uniform\"", "dist = \"gauss\"", "params[0].dist"),
        (
            "controller = \"pid\"",
            "controller = \"lqr\"",
            "controllers[1].controller",
        ),
        ("scenarios = [\"A\"]", "scenarios = [\"Q\"]", "scenarios[0]"),
        ("low = 0.7", "low = 0.7\nmean = 1.0", "params[0].mean"),
        ("low = 0.7", "low = 0.7\nlw = 1.0", "params[0].lw"),
        ("low = 0.7", "low = \"x\"", "params[0].low"),
        ("low = 0.7", "", "params[0].low"),
        ("dist = \"uniform\"", "", "params[0]"),
        ("seed = 7", "seed = 7\nrunz = 3", "runz"),
        ("name = \"mass\"", "name = \"run\"", "params[0].name"),
        (
            "observer = \"gyro\"",
            "observer = \"gyro\"\nset = { \"a b\" = 1 }",
            "controllers[1].set.a b",
        ),
    ];
    for (from, to, field) in cases {
        assert!(GOOD.contains(from), "{from}");
        refusal(&GOOD.replace(from, to), field);
    }
}

#[test]
fn a_uniform_parameter_takes_low_and_high_and_the_target_fields() {
    let s = spec(&with_param(
        "dist = \"uniform\"\nlow = 1\nhigh = 2.5\nrelative = true",
    ))
    .expect("uniform");
    let p = &s.params[0];
    assert_eq!(
        p.dist,
        Dist::Uniform {
            low: 1.0,
            high: 2.5
        }
    );
    assert!(p.relative);
    assert_eq!(p.keys, vec!["plant.mismatch.mass".to_string()]);
    let s = spec(&with_param(
        "dist = \"uniform\"\nlow = 0.5\nhigh = 1.5\nindex = 2\nkeys = [\"plant.initial_state\"]",
    )
    .replace("key = \"plant.mismatch.mass\"\n", ""))
    .expect("uniform with keys and index");
    assert_eq!(s.params[0].index, Some(2));
    assert_eq!(s.params[0].keys, vec!["plant.initial_state".to_string()]);
}

#[test]
fn a_uniform_parameter_refuses_every_other_distributions_field() {
    for extra in [
        "mean = 1.0",
        "std = 0.1",
        "min = 0.0",
        "max = 2.0",
        "values = [1.0]",
    ] {
        let field = extra.split(' ').next().expect("field");
        let e = refusal(
            &with_param(&format!("dist = \"uniform\"\nlow = 1\nhigh = 2\n{extra}")),
            &format!("params[0].{field}"),
        );
        assert!(e.contains("not a field of a `uniform` parameter"), "{e}");
    }
}

#[test]
fn a_normal_parameter_takes_mean_std_and_an_optional_clip_range() {
    let s = spec(&with_param(
        "dist = \"normal\"\nmean = 1.0\nstd = 0.2\nmin = 0.5\nmax = 1.5",
    ))
    .expect("normal");
    assert_eq!(
        s.params[0].dist,
        Dist::Normal {
            mean: 1.0,
            std: 0.2,
            min: 0.5,
            max: 1.5
        }
    );
    let s = spec(&with_param("dist = \"normal\"\nmean = -3\nstd = 2")).expect("unclipped");
    assert_eq!(
        s.params[0].dist,
        Dist::Normal {
            mean: -3.0,
            std: 2.0,
            min: f64::NEG_INFINITY,
            max: f64::INFINITY
        }
    );
    refusal(
        &with_param("dist = \"normal\"\nmean = 1.0\nmin = 0.5"),
        "params[0].std",
    );
}

#[test]
fn a_normal_parameter_refuses_every_other_distributions_field() {
    for extra in ["low = 0.0", "high = 2.0", "values = [1.0]"] {
        let field = extra.split(' ').next().expect("field");
        let e = refusal(
            &with_param(&format!("dist = \"normal\"\nmean = 1\nstd = 0.1\n{extra}")),
            &format!("params[0].{field}"),
        );
        assert!(e.contains("not a field of a `normal` parameter"), "{e}");
    }
}

#[test]
fn a_normal_parameter_whose_mean_lies_outside_its_clip_range_is_refused() {
    for clip in [
        "min = 1.5",
        "max = 0.5",
        "min = 1.1\nmax = 2.0",
        "min = -2\nmax = 0.9",
    ] {
        let e = refusal(
            &with_param(&format!("dist = \"normal\"\nmean = 1.0\nstd = 0.1\n{clip}")),
            "params[0].mean",
        );
        assert!(e.contains("outside the clip range"), "{e}");
    }
    // On the bound is inside.
    for clip in ["min = 1.0", "max = 1.0"] {
        spec(&with_param(&format!(
            "dist = \"normal\"\nmean = 1.0\nstd = 0.1\n{clip}"
        )))
        .expect(clip);
    }
}

#[test]
fn a_choice_parameter_takes_its_values() {
    let s = spec(&with_param("dist = \"choice\"\nvalues = [1.0, 2, 0.5]")).expect("choice");
    assert_eq!(
        s.params[0].dist,
        Dist::Choice {
            values: vec![1.0.into(), 2.into(), 0.5.into()]
        }
    );
    assert!(s.params[0].is_numeric());
    let s = spec(&with_param("dist = \"choice\"\nvalues = [\"a\", \"b\"]")).expect("words");
    assert!(!s.params[0].is_numeric());
    refusal(
        &with_param("dist = \"choice\"\nvalues = []"),
        "params[0].values",
    );
    refusal(
        &with_param("dist = \"choice\"\nvalues = [\"a\"]\nrelative = true"),
        "params[0].relative",
    );
}

#[test]
fn a_choice_parameter_refuses_every_other_distributions_field() {
    for extra in [
        "low = 0.0",
        "high = 2.0",
        "mean = 1.0",
        "std = 0.1",
        "min = 0.0",
        "max = 2.0",
    ] {
        let field = extra.split(' ').next().expect("field");
        let e = refusal(
            &with_param(&format!("dist = \"choice\"\nvalues = [1.0]\n{extra}")),
            &format!("params[0].{field}"),
        );
        assert!(e.contains("not a field of a `choice` parameter"), "{e}");
    }
}
