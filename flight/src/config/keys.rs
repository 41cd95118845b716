//! Every key a config may hold, read from the very serde definitions that
//! refuse unknown keys (`deny_unknown_fields` on every section): a tracing
//! deserializer walks [`FlightConfig`]'s `Deserialize` and records each
//! field it is asked for, with its type, guided by the scenario defaults
//! (the bottom layer of [`super::load_with`]) so that every value it hands
//! back passes the types' own parsing. With the defaults of each scenario
//! and the refusals of [`super::load()`] for a few probe values, this is the
//! key table of the reference (docs/reference/config.md).

use std::cell::RefCell;
use std::fmt;

use serde::de::{self, DeserializeOwned, Visitor};

use super::{load, FlightConfig, Overrides, Scenario};

/// What a key holds, as serde asks for it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// `true` or `false`.
    Bool,
    /// A whole number.
    Integer,
    /// A number.
    Float,
    /// Text (or a value written as text, such as `pipeline.wait`).
    String,
    /// One of these names.
    Enum(Vec<&'static str>),
    /// An array of these, of a fixed length (`Some`) or any.
    Array(Box<Kind>, Option<usize>),
    /// A section of named keys (each traced on its own).
    Section,
    /// A table of any keys (or a value serde does not describe).
    Table,
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Kind::Bool => f.write_str("bool"),
            Kind::Integer => f.write_str("integer"),
            Kind::Float => f.write_str("float"),
            Kind::String => f.write_str("string"),
            Kind::Enum(v) => write!(f, "one of {}", v.join(", ")),
            Kind::Array(k, _) if **k == Kind::Section => f.write_str("array of tables"),
            Kind::Array(k, Some(n)) => write!(f, "array of {n} {k}"),
            Kind::Array(k, None) => write!(f, "array of {k}"),
            Kind::Section | Kind::Table => f.write_str("table"),
        }
    }
}

/// One key as serde knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// The dotted path, as `--set` takes it (`plant.params.mass_kg`).
    pub path: String,
    /// The Rust type whose field it is (`QuadParams`), for its documentation.
    pub owner: &'static str,
    /// The field's name in that type.
    pub name: &'static str,
    /// What it holds.
    pub kind: Kind,
    /// Whether it may be left out with no value at all (an `Option`).
    pub optional: bool,
}

/// Trace `T`'s `Deserialize`: every field it asks for, in order, its
/// values guided by `sample` (a value of the same shape, e.g. the defaults).
pub fn trace<T: DeserializeOwned>(sample: &toml::Value) -> Vec<Field> {
    let log = RefCell::new(Vec::new());
    let t = Tracer {
        log: &log,
        path: String::new(),
        owner: "",
        name: "",
        optional: false,
        sample: Some(sample),
    };
    // A value the types refuse ends the trace of its section early; the
    // keys seen up to there are still the keys (tests check the whole).
    let _ = T::deserialize(t);
    log.into_inner()
}

/// A config key for the reference: serde's view, the defaults of every
/// scenario and what the validation refuses.
#[derive(Debug, Clone, PartialEq)]
pub struct Key {
    /// The key as serde traces it.
    pub field: Field,
    /// The default of each scenario, in [`Scenario::ALL`] order (`None`: no value).
    pub defaults: Vec<Option<toml::Value>>,
    /// Probe values the loader refuses, with its reason (`("0", "must be > 0")`).
    pub refused: Vec<(String, String)>,
}

/// Every key of [`FlightConfig`] below a section, in definition order.
pub fn config_keys() -> Vec<Key> {
    let tables: Vec<toml::Value> = Scenario::ALL
        .iter()
        .map(|s| {
            toml::Value::try_from(FlightConfig::for_scenario(*s))
                .unwrap_or(toml::Value::Table(Default::default()))
        })
        .collect();
    let mut fields: Vec<Field> = Vec::new();
    for t in &tables {
        for f in trace::<FlightConfig>(t) {
            if !fields.iter().any(|g| g.path == f.path) {
                fields.push(f);
            }
        }
    }
    fields
        .into_iter()
        .filter(|f| f.kind != Kind::Section)
        .map(|field| {
            let defaults = tables
                .iter()
                .map(|t| lookup(t, &field.path).cloned())
                .collect();
            let refused = probe(&field);
            Key {
                field,
                defaults,
                refused,
            }
        })
        .collect()
}

/// The value at dotted `path` of `v`.
pub fn lookup<'a>(v: &'a toml::Value, path: &str) -> Option<&'a toml::Value> {
    path.split('.').try_fold(v, |v, k| v.get(k))
}

/// Keys that only mean something with others set: the probes set those too.
const CONTEXT: [(&str, &[(&str, &str)]); 1] =
    [("swap.", &[("swap.at_s", "1"), ("swap.to", "smc")])];

/// What the loader says of a few probe values of a number key (scenario
/// B's defaults otherwise): the refusals that name the key itself.
fn probe(f: &Field) -> Vec<(String, String)> {
    let probes: &[&str] = match f.kind {
        Kind::Float => &["-1", "0", "1e9"],
        Kind::Integer => &["0", "1000000000"],
        _ => return Vec::new(),
    };
    let context: Vec<(String, String)> = CONTEXT
        .iter()
        .filter(|(prefix, _)| f.path.starts_with(prefix))
        .flat_map(|(_, sets)| sets.iter())
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let mut out = Vec::new();
    for p in probes {
        let mut sets = context.clone();
        sets.push((f.path.clone(), p.to_string()));
        let o = Overrides {
            scenario: Some(Scenario::B),
            config_file: None,
            sets,
        };
        if let Err(super::LoadError::Field(e)) = load(&o) {
            if e.field == f.path {
                let reason = match e.reason.find(", got ") {
                    Some(i) => e.reason[..i].to_string(),
                    None => e.reason,
                };
                out.push((p.to_string(), reason));
            }
        }
    }
    out
}

/// Why a trace stopped (a value a type refused).
#[derive(Debug)]
struct Stop(String);

impl fmt::Display for Stop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Stop {}

impl de::Error for Stop {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Stop(msg.to_string())
    }
}

/// The deserializer that records what is asked of it at `path`.
struct Tracer<'a> {
    log: &'a RefCell<Vec<Field>>,
    path: String,
    owner: &'static str,
    name: &'static str,
    optional: bool,
    /// The sample's value here, if it has one.
    sample: Option<&'a toml::Value>,
}

impl<'a> Tracer<'a> {
    fn record(&self, kind: Kind) {
        if self.path.is_empty() {
            return;
        }
        let mut log = self.log.borrow_mut();
        if let Some(f) = log.iter_mut().find(|f| f.path == self.path) {
            f.optional |= self.optional;
            return;
        }
        log.push(Field {
            path: self.path.clone(),
            owner: self.owner,
            name: self.name,
            kind,
            optional: self.optional,
        });
    }

    /// The tracer of element `i` of an array here (recorded under `path[]`).
    fn element(&self, i: usize) -> Tracer<'a> {
        Tracer {
            log: self.log,
            path: format!("{}[]", self.path),
            owner: self.owner,
            name: self.name,
            optional: false,
            sample: self.sample.and_then(|s| s.get(i)),
        }
    }

    /// What was recorded for the elements (taken out of the log).
    fn take_element_kind(&self) -> Kind {
        let path = format!("{}[]", self.path);
        let mut log = self.log.borrow_mut();
        match log.iter().position(|f| f.path == path) {
            Some(i) => log.remove(i).kind,
            None => Kind::Table,
        }
    }

    fn integer(&self) -> u64 {
        self.sample
            .and_then(toml::Value::as_integer)
            .map_or(0, |i| i.max(0) as u64)
    }
}

/// The fields of a struct, one after the other, each traced below the struct's path.
struct Fields<'p, 'a> {
    parent: &'p Tracer<'a>,
    owner: &'static str,
    fields: std::slice::Iter<'static, &'static str>,
    current: &'static str,
}

impl<'de> de::MapAccess<'de> for Fields<'_, '_> {
    type Error = Stop;

    fn next_key_seed<K: de::DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Stop> {
        let Some(name) = self.fields.next() else {
            return Ok(None);
        };
        self.current = name;
        seed.deserialize(de::value::StrDeserializer::<Stop>::new(name))
            .map(Some)
    }

    fn next_value_seed<V: de::DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, Stop> {
        let p = self.parent;
        let path = if p.path.is_empty() {
            self.current.to_string()
        } else {
            format!("{}.{}", p.path, self.current)
        };
        seed.deserialize(Tracer {
            log: p.log,
            path,
            owner: self.owner,
            name: self.current,
            optional: false,
            sample: p.sample.and_then(|s| s.get(self.current)),
        })
    }
}

/// `n` elements (or one, for an array of any length), each traced as `tracer`'s elements.
struct Elements<'p, 'a> {
    parent: &'p Tracer<'a>,
    next: usize,
    len: usize,
}

impl<'de> de::SeqAccess<'de> for Elements<'_, '_> {
    type Error = Stop;

    fn next_element_seed<T: de::DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Stop> {
        if self.next == self.len {
            return Ok(None);
        }
        self.next += 1;
        seed.deserialize(self.parent.element(self.next - 1))
            .map(Some)
    }
}

/// An enum's variant: the sample's, or the first.
struct Variant<'a> {
    parent: Tracer<'a>,
    name: &'static str,
}

impl<'de, 'a> de::EnumAccess<'de> for Variant<'a> {
    type Error = Stop;
    type Variant = Tracer<'a>;

    fn variant_seed<V: de::DeserializeSeed<'de>>(
        self,
        seed: V,
    ) -> Result<(V::Value, Tracer<'a>), Stop> {
        let v = seed.deserialize(de::value::StrDeserializer::<Stop>::new(self.name))?;
        Ok((v, self.parent))
    }
}

impl<'de> de::VariantAccess<'de> for Tracer<'_> {
    type Error = Stop;

    fn unit_variant(self) -> Result<(), Stop> {
        Ok(())
    }

    fn newtype_variant_seed<T: de::DeserializeSeed<'de>>(self, seed: T) -> Result<T::Value, Stop> {
        seed.deserialize(self)
    }

    fn tuple_variant<V: Visitor<'de>>(self, len: usize, visitor: V) -> Result<V::Value, Stop> {
        de::Deserializer::deserialize_tuple(self, len, visitor)
    }

    fn struct_variant<V: Visitor<'de>>(
        self,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Stop> {
        de::Deserializer::deserialize_struct(self, "", fields, visitor)
    }
}

impl<'de> de::Deserializer<'de> for Tracer<'_> {
    type Error = Stop;

    /// A value serde does not describe (an internally tagged enum, a raw
    /// TOML value): a table, handed the sample to read.
    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        self.record(Kind::Table);
        match self.sample {
            Some(s) => {
                de::Deserializer::deserialize_any(s.clone(), visitor).map_err(de::Error::custom)
            }
            None => visitor.visit_map(de::value::MapDeserializer::new(std::iter::empty::<(
                &str,
                &str,
            )>())),
        }
    }

    fn deserialize_bool<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        self.record(Kind::Bool);
        visitor.visit_bool(self.sample.and_then(toml::Value::as_bool).unwrap_or(false))
    }

    fn deserialize_i8<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_u64(v)
    }
    fn deserialize_i16<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_u64(v)
    }
    fn deserialize_i32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_u64(v)
    }
    fn deserialize_i64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_u64(v)
    }
    fn deserialize_u8<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_u64(v)
    }
    fn deserialize_u16<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_u64(v)
    }
    fn deserialize_u32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_u64(v)
    }

    fn deserialize_u64<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        self.record(Kind::Integer);
        visitor.visit_u64(self.integer())
    }

    fn deserialize_f32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_f64(v)
    }

    fn deserialize_f64<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        self.record(Kind::Float);
        let x = match self.sample {
            Some(toml::Value::Float(x)) => *x,
            Some(toml::Value::Integer(i)) => *i as f64,
            _ => 0.0,
        };
        visitor.visit_f64(x)
    }

    fn deserialize_char<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_string(v)
    }
    fn deserialize_str<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_string(v)
    }

    fn deserialize_string<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        self.record(Kind::String);
        visitor.visit_str(self.sample.and_then(toml::Value::as_str).unwrap_or(""))
    }

    fn deserialize_bytes<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_string(v)
    }
    fn deserialize_byte_buf<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_string(v)
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        visitor.visit_some(Tracer {
            optional: true,
            ..self
        })
    }

    fn deserialize_unit<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        visitor.visit_unit()
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Stop> {
        visitor.visit_unit()
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Stop> {
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        let v = visitor.visit_seq(Elements {
            parent: &self,
            next: 0,
            len: 1,
        })?;
        let element = self.take_element_kind();
        self.record(Kind::Array(Box::new(element), None));
        Ok(v)
    }

    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, visitor: V) -> Result<V::Value, Stop> {
        let v = visitor.visit_seq(Elements {
            parent: &self,
            next: 0,
            len,
        })?;
        let element = self.take_element_kind();
        self.record(Kind::Array(Box::new(element), Some(len)));
        Ok(v)
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, Stop> {
        self.deserialize_tuple(len, visitor)
    }

    fn deserialize_map<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        self.record(Kind::Table);
        visitor.visit_map(de::value::MapDeserializer::new(std::iter::empty::<(
            &str,
            &str,
        )>()))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Stop> {
        self.record(Kind::Section);
        visitor.visit_map(Fields {
            parent: &self,
            owner: name,
            fields: fields.iter(),
            current: "",
        })
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Stop> {
        self.record(Kind::Enum(variants.to_vec()));
        let chosen = self.sample.and_then(toml::Value::as_str);
        let name = variants
            .iter()
            .find(|v| Some(**v) == chosen)
            .or_else(|| variants.first())
            .copied()
            .unwrap_or("");
        visitor.visit_enum(Variant { parent: self, name })
    }

    fn deserialize_identifier<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Stop> {
        self.deserialize_string(v)
    }

    fn deserialize_ignored_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Stop> {
        visitor.visit_unit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every leaf of `v` as a dotted path (array elements not followed).
    fn leaves(v: &toml::Value, path: &str, out: &mut Vec<String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    leaves(v, &p, out);
                }
            }
            _ => out.push(path.to_string()),
        }
    }

    #[test]
    fn every_key_of_the_defaults_is_traced_and_typed() {
        let keys = config_keys();
        let traced: Vec<&str> = keys.iter().map(|k| k.field.path.as_str()).collect();
        for s in Scenario::ALL {
            let t = toml::Value::try_from(FlightConfig::for_scenario(s)).expect("toml");
            let mut all = Vec::new();
            leaves(&t, "", &mut all);
            for p in all {
                // An internally tagged enum (`reference`) is one table to serde.
                let covered = traced.contains(&p.as_str())
                    || traced.iter().any(|t| p.starts_with(&format!("{t}.")));
                assert!(covered, "{p} of scenario {} is not traced", s.name());
            }
        }
        let find = |p: &str| keys.iter().find(|k| k.field.path == p).expect(p);
        let mass = find("plant.params.mass_kg");
        assert_eq!(
            (mass.field.owner, mass.field.kind.clone()),
            ("QuadParams", Kind::Float)
        );
        assert_eq!(mass.defaults[0], Some(toml::Value::Float(0.23)));
        assert_eq!(
            mass.refused,
            [
                ("-1".to_string(), "must be > 0".to_string()),
                ("0".into(), "must be > 0".into())
            ]
        );
        let c = find("controller");
        assert_eq!(c.field.kind, Kind::Enum(vec!["nsmc", "smc", "pid"]));
        let rate = find("pipeline.rate_hz");
        assert!(rate.field.optional && rate.defaults.iter().all(Option::is_none));
        assert_eq!(
            find("plant.initial_state").field.kind.to_string(),
            "array of 12 float"
        );
        assert_eq!(
            find("swap.to").field.kind.to_string(),
            "one of nsmc, smc, pid"
        );
        assert!(find("swap.at_s").refused.iter().any(|(p, _)| p == "0"));
    }

    #[test]
    fn a_key_serde_refuses_is_not_traced() {
        let keys = config_keys();
        assert!(keys.iter().all(|k| !k.field.path.contains("massx")));
        let o = Overrides {
            sets: vec![("plant.params.massx".into(), "1".into())],
            ..Default::default()
        };
        assert!(load(&o).is_err(), "the same table refuses it");
    }
}
