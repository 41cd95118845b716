//! The draws of one run. Run `i` of a sweep with base seed `s` draws from
//! ChaCha8 seeded with `s` on stream `i` (`set_stream`): its values depend on
//! `(s, i)` alone, not on the shard, the thread or the other runs, and every
//! controller and scenario of the run flies the same values. The first
//! draw is the flight's seed (disturbance and noise, `seed`; 63 bits, as
//! TOML integers are `i64`), then one
//! value per parameter in spec order.
//!
//! A drawn value becomes `--set KEY=VALUE` text ([`value_text`]): the sweep
//! loads each run's config from that text, exactly as `orchestrator sim
//! --set` does, so the replay command flies the same config.

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};

use crate::spec::{Dist, Param, Spec, SpecError};

/// What run `index` drew.
#[derive(Debug, Clone, PartialEq)]
pub struct Draw {
    /// The run's index in the sweep.
    pub index: u64,
    /// The flight's seed (`--seed`).
    pub seed: u64,
    /// One value per [`Spec::params`], in order (a factor when the parameter is relative).
    pub values: Vec<toml::Value>,
}

/// Draw run `index` of `spec`.
pub fn draw(spec: &Spec, index: u64) -> Draw {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    rng.set_stream(index);
    // TOML integers (and so `--set seed=`) are i64: 63 bits.
    let seed = rng.next_u64() >> 1;
    let values = spec
        .params
        .iter()
        .map(|p| sample(&p.dist, &mut rng))
        .collect();
    Draw {
        index,
        seed,
        values,
    }
}

fn sample(d: &Dist, rng: &mut ChaCha8Rng) -> toml::Value {
    match d {
        Dist::Uniform { low, high } => match Uniform::new(*low, *high) {
            Ok(u) => u.sample(rng).into(),
            Err(_) => (*low).into(),
        },
        Dist::Normal {
            mean,
            std,
            min,
            max,
        } => match Normal::new(*mean, *std) {
            Ok(n) => n.sample(rng).clamp(*min, *max).into(),
            Err(_) => (*mean).into(),
        },
        Dist::Choice { values } => values[rng.random_range(0..values.len())].clone(),
    }
}

/// A TOML value as `--set` text that parses back to the same value: floats
/// in Rust's shortest round-trip form (`{:?}`: `1.0`, `2.5e-7`), arrays
/// without spaces, plain words bare, other strings quoted.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => format!("{x:?}"),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Boolean(b) => b.to_string(),
        toml::Value::String(s)
            if !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                && s.parse::<f64>().is_err()
                && s != "true"
                && s != "false" =>
        {
            s.clone()
        }
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(value_text).collect();
            format!("[{}]", items.join(","))
        }
        other => other.to_string(),
    }
}

/// The value at dotted `key` in `t`.
fn get<'a>(t: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let mut cur = t.get(parts.next()?)?;
    for p in parts {
        cur = cur.as_table()?.get(p)?;
    }
    Some(cur)
}

fn num(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Why a drawn value cannot be applied to its key (a spec that does not
/// fit the config: refused input).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ApplyError {
    /// A relative parameter's key holds no number.
    #[error("`{0}` is not a number, so it cannot be relative")]
    NotNumber(String),
    /// An indexed parameter's array is shorter than its index.
    #[error("`{key}` has no element {index}")]
    NoElement {
        /// The config key.
        key: String,
        /// The parameter's `index`.
        index: usize,
    },
    /// An indexed parameter's key holds no array.
    #[error("`{0}` is not an array, so `index` does not apply")]
    NotArray(String),
    /// A relative parameter's key is not in the scenario's config.
    #[error("`{0}` has no value to be relative to")]
    NoBase(String),
}

/// The new value of one key: `drawn` (absolute) or `drawn * base`
/// (relative), into element `index` of an array or the whole value.
pub fn apply(
    p: &Param,
    base: Option<&toml::Value>,
    drawn: &toml::Value,
    key: &str,
) -> Result<toml::Value, ApplyError> {
    let scaled = |b: &toml::Value| -> Result<toml::Value, ApplyError> {
        if !p.relative {
            return Ok(drawn.clone());
        }
        match (num(b), num(drawn)) {
            (Some(b), Some(f)) => Ok((b * f).into()),
            _ => Err(ApplyError::NotNumber(key.to_string())),
        }
    };
    match (p.index, base) {
        (Some(i), Some(toml::Value::Array(a))) => {
            let mut a = a.clone();
            let slot = a.get_mut(i).ok_or_else(|| ApplyError::NoElement {
                key: key.to_string(),
                index: i,
            })?;
            *slot = scaled(slot)?;
            Ok(toml::Value::Array(a))
        }
        (Some(_), _) => Err(ApplyError::NotArray(key.to_string())),
        (None, Some(toml::Value::Array(a))) if p.relative => Ok(toml::Value::Array(
            a.iter().map(scaled).collect::<Result<_, _>>()?,
        )),
        (None, Some(b)) => scaled(b),
        (None, None) if !p.relative => Ok(drawn.clone()),
        (None, None) => Err(ApplyError::NoBase(key.to_string())),
    }
}

/// The `--set` pairs of a run on top of `base` (the scenario's config with
/// the spec's fixed `set`, as a TOML table): each drawn key with its final
/// value, in the order the keys were first touched.
pub fn run_sets(
    spec: &Spec,
    base: &toml::Table,
    d: &Draw,
) -> Result<Vec<(String, String)>, SpecError> {
    let mut touched: Vec<(String, toml::Value)> = Vec::new();
    for (i, (p, v)) in spec.params.iter().zip(&d.values).enumerate() {
        for key in &p.keys {
            let cur = touched
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v)
                .or_else(|| get(base, key));
            let new = apply(p, cur, v, key)
                .map_err(|e| SpecError::field(format!("params[{i}]"), e.to_string()))?;
            match touched.iter_mut().find(|(k, _)| k == key) {
                Some(slot) => slot.1 = new,
                None => touched.push((key.clone(), new)),
            }
        }
    }
    Ok(touched
        .into_iter()
        .map(|(k, v)| (k, value_text(&v)))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> Spec {
        let t: toml::Table = r#"
runs = 4
seed = 11
scenarios = ["A"]
[[controllers]]
controller = "pid"
observer = "gyro"
[[params]]
name = "mass"
key = "plant.mismatch.mass"
dist = "uniform"
low = 0.7
high = 1.3
[[params]]
name = "dist"
key = "plant.noise.disturbance_std"
relative = true
dist = "normal"
mean = 1.0
std = 0.5
min = 0.5
max = 5.0
[[params]]
name = "phi0"
key = "plant.initial_state"
index = 0
dist = "choice"
values = [0.1, 0.2]
"#
        .parse()
        .expect("toml");
        Spec::from_table(t).expect("spec")
    }

    #[test]
    fn draws_depend_on_seed_and_index_only() {
        let s = spec();
        assert_eq!(draw(&s, 3), draw(&s, 3));
        assert_ne!(draw(&s, 3), draw(&s, 2));
        let mut other = s.clone();
        other.seed = 12;
        assert_ne!(draw(&other, 3).seed, draw(&s, 3).seed);
        for i in 0..50 {
            let d = draw(&s, i);
            let m = d.values[0].as_float().expect("f64");
            assert!((0.7..1.3).contains(&m));
            let f = d.values[1].as_float().expect("f64");
            assert!((0.5..=5.0).contains(&f));
        }
    }

    #[test]
    fn text_round_trips_through_the_set_parser() {
        for v in [
            toml::Value::Float(0.1 + 0.2),
            toml::Value::Float(1.0),
            toml::Value::Float(2.5e-7),
            toml::Value::Array(vec![1.5.into(), 2.0.into()]),
            toml::Value::String("linear".into()),
            toml::Value::String("two words".into()),
        ] {
            let text = value_text(&v);
            let back: toml::Table = format!("v = {text}").parse().unwrap_or_else(|_| {
                let mut t = toml::Table::new();
                t.insert("v".into(), toml::Value::String(text.clone()));
                t
            });
            assert_eq!(back["v"], v, "{text}");
        }
    }

    #[test]
    fn relative_and_indexed_values() {
        let s = spec();
        let cfg = quad_flight::config::FlightConfig::for_scenario(quad_flight::config::Scenario::A);
        let base = match toml::Value::try_from(&cfg).expect("toml") {
            toml::Value::Table(t) => t,
            _ => unreachable!("a struct is a table"),
        };
        let d = draw(&s, 0);
        let sets = run_sets(&s, &base, &d).expect("sets");
        assert_eq!(sets[0].0, "plant.mismatch.mass");
        let f = d.values[1].as_float().expect("f64");
        let want: Vec<String> = cfg
            .plant
            .noise
            .disturbance_std
            .iter()
            .map(|b| format!("{:?}", b * f))
            .collect();
        assert_eq!(sets[1].1, format!("[{}]", want.join(",")));
        assert!(sets[2]
            .1
            .starts_with(&format!("[{}", value_text(&d.values[2]))));
    }
}
