//! docs/reference/sweep-spec.md: every key of a sweep spec, from
//! [`quad_sweep::spec::keys`] (serde's view of the spec and the field
//! tables its checks use), each with what it means.

use quad_flight::config::keys::{lookup, Field};
use quad_sweep::spec::{self, Success, MAX_RUNS, RESERVED};

use super::source_docs::SourceDocs;
use super::{cell, GENERATED};

/// What each key means, by its path (a `[[params]]` field by its name);
/// the test checks that these are exactly the keys the spec has
/// (`[success]`'s come from its docs).
fn meanings() -> Vec<(&'static str, String)> {
    vec![
        ("runs", format!("Runs per scenario and controller, 1..={MAX_RUNS} (`sweep --runs` overrides it).")),
        ("seed", "Base seed: run `i`'s draws come from (`seed`, `i`) alone, whatever the shard.".to_string()),
        ("scenarios", "The scenarios flown (`A`, `B`, `C`), each listed once.".to_string()),
        ("set", "Fixed config overrides for every run, `KEY = VALUE` as `--set` takes them (see config.md). Default: none.".to_string()),
        ("controllers", "The compared controllers, at least one: `[[controllers]]` below.".to_string()),
        ("params", "The drawn parameters: `[[params]]` below. Default: none.".to_string()),
        ("success", "When a run counts as a success, besides flying its whole duration: `[success]` below.".to_string()),
        ("controllers[].name", "Label in the results, a word used once. Default: `<controller>-<observer>`.".to_string()),
        ("controllers[].controller", "The law: `nsmc`, `smc` or `pid`.".to_string()),
        ("controllers[].observer", "The estimator: `smo`, `fd` or `gyro`.".to_string()),
        ("controllers[].set", "Fixed config overrides for this controller only (as the top-level `set`).".to_string()),
        ("name", format!("Column name in `runs.parquet`: letters, digits and `_`, used once, none of {}.", RESERVED.join(", "))),
        ("key", "The config key set to the drawn value (dotted, as `--set` takes it). Exactly one of `key` and `keys`.".to_string()),
        ("keys", "Several config keys set to the same drawn value (non-empty).".to_string()),
        ("index", "Set only this element of an array value (e.g. `plant.initial_state`).".to_string()),
        ("relative", "`true`: the drawn value multiplies the scenario's value of each key (element by element for arrays) instead of replacing it; needs numbers. Default `false`.".to_string()),
        ("dist", "`uniform`, `normal` or `choice`: which of the fields below the parameter takes.".to_string()),
        ("low", "Lower bound of the draws (finite).".to_string()),
        ("high", "Upper bound, above `low`: draws lie in [`low`, `high`).".to_string()),
        ("mean", "Mean (finite, inside [`min`, `max`]).".to_string()),
        ("std", "Standard deviation, above 0.".to_string()),
        ("min", "Optional: draws are clipped to at least this.".to_string()),
        ("max", "Optional: draws are clipped to at most this (above `min`).".to_string()),
        ("values", "The values, each equally likely (TOML literals; numbers make a number column), non-empty.".to_string()),
    ]
}

fn meaning(path: &str) -> Option<String> {
    meanings()
        .into_iter()
        .find(|(k, _)| *k == path)
        .map(|(_, m)| m)
}

/// The whole page.
pub fn markdown(docs: &SourceDocs) -> String {
    let k = spec::keys();
    let mut md = format!(
        "# Sweep spec keys\n\n{GENERATED}\n\n\
A sweep spec (`sweeps/robustness.toml`) is a TOML file read in two steps: \
serde takes the tables below and refuses any other key, then every value is \
checked; a refusal is one line naming the field by its path \
(`params[2].high`, `controllers[0].controller`) and `sweep` exits 2. The \
keys are read from those definitions, and a `[[params]]` entry's from the \
one table its fields are checked against.\n"
    );
    let sections = [
        ("", "Top level"),
        (
            "controllers[]",
            "`[[controllers]]`: one per compared controller",
        ),
        ("success", "`[success]`"),
    ];
    for (prefix, title) in sections {
        md.push_str(&format!(
            "\n## {title}\n\n| Key | Type | Default | Description |\n|---|---|---|---|\n"
        ));
        for f in k.fields.iter().filter(|f| parent(&f.path) == prefix) {
            md.push_str(&field_row(f, docs));
        }
    }
    md.push_str(
        "\n## `[[params]]`: one per drawn parameter\n\n| Key | Taken by | Description |\n|---|---|---|\n",
    );
    for name in k.param_fields {
        md.push_str(&format!(
            "| `{name}` | every parameter | {} |\n",
            cell(&meaning(name).unwrap_or_default())
        ));
    }
    for (dist, fields) in &k.dist_fields {
        for name in *fields {
            md.push_str(&format!(
                "| `{name}` | `dist = \"{dist}\"` | {} |\n",
                cell(&meaning(name).unwrap_or_default())
            ));
        }
    }
    md
}

/// The table a key is in: `success` for `success.max_pos_rms_m`, `""` at the top.
fn parent(path: &str) -> &str {
    path.rsplit_once('.').map_or("", |(p, _)| p)
}

fn field_row(f: &Field, docs: &SourceDocs) -> String {
    let (desc, default) = if f.path.starts_with("success.") {
        let d = toml::Value::try_from(Success::default()).expect("a table");
        let v = lookup(&d, f.name)
            .map(|v| format!("`{v}`"))
            .unwrap_or_default();
        (
            docs.field("Success", f.name)
                .unwrap_or_default()
                .to_string(),
            v,
        )
    } else {
        (meaning(&f.path).unwrap_or_default(), String::new())
    };
    let kind = if f.optional {
        format!("{}, optional", f.kind)
    } else {
        f.kind.to_string()
    };
    format!(
        "| `{}` | {kind} | {default} | {} |\n",
        leaf(&f.path),
        cell(&desc)
    )
}

/// The key as written in its table (`name` for `controllers[].name`).
fn leaf(path: &str) -> &str {
    path.rsplit_once('.').map_or(path, |(_, l)| l)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_of_the_spec_has_a_meaning_and_every_meaning_a_key() {
        let k = spec::keys();
        let mut keys: Vec<String> = k
            .fields
            .iter()
            .filter(|f| !f.path.starts_with("success."))
            .map(|f| f.path.clone())
            .collect();
        let params = k
            .param_fields
            .iter()
            .chain(k.dist_fields.iter().flat_map(|(_, f)| f.iter()));
        keys.extend(params.map(|n| n.to_string()));
        for key in &keys {
            assert!(
                meaning(key).is_some(),
                "sweep spec key `{key}` has no meaning in sweep_md.rs"
            );
        }
        for (meant, _) in meanings() {
            assert!(
                keys.iter().any(|k| k == meant),
                "`{meant}` is not a key of the spec"
            );
        }
        assert!(k.fields.iter().any(|f| f.path == "success.settle_within_s"));
    }
}
