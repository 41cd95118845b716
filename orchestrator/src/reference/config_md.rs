//! docs/reference/config.md: every config key, from
//! [`quad_flight::config::keys`] (serde's own view of the config, the
//! scenario defaults, the loader's refusals) with the doc of the field
//! that holds it.

use quad_flight::config::keys::{config_keys, Key, Kind};
use quad_flight::config::Scenario;

use super::source_docs::SourceDocs;
use super::{cell, GENERATED};
use crate::cli::OPTION_FIELDS;

/// The sections of the page: a key's first segment, in this order.
const SECTIONS: [(&str, &str); 7] = [
    ("", "Top level"),
    ("plant", "`plant`: the quadrotor"),
    ("estimator", "`estimator`: the observer"),
    ("control", "`control`: the control laws"),
    ("pipeline", "`pipeline`: `launch` and `bench` only"),
    ("swap", "`swap`: hot swap (optional section)"),
    ("record", "`record`: the flight record"),
];

/// The whole page.
pub fn markdown(docs: &SourceDocs) -> String {
    let keys = config_keys();
    let mut md = format!(
        "# Configuration keys\n\n{GENERATED}\n\n\
A flight's configuration is merged from, a later layer winning: the \
scenario's defaults (`--scenario`, else the file's `scenario`, else B), the \
`--config` TOML file, the named options (`--seed`, `--dt`, ...), then every \
`--set KEY=VALUE` in order. `--set` takes the dotted keys below; a value is \
read as a TOML literal when it parses as one (`1`, `2.5`, `true`, \
`[1, 2]`, `\"s\"`), else as a bare string (`nsmc`).\n\n\
These are all the keys there are: the table is read from the same serde \
definitions that refuse any other key, naming it. *Default* is each \
scenario's value (`—`: none unless set, the description says what then); *Refused* is what the loader says \
of the probe values -1, 0 and 1e9 (0 and 1e9 for whole numbers), so the \
bounds shown are the checks themselves.\n"
    );
    for (prefix, title) in SECTIONS {
        let rows: Vec<&Key> = keys
            .iter()
            .filter(|k| section(&k.field.path) == prefix)
            .collect();
        md.push_str(&format!(
            "\n## {title}\n\n| Key | Type | Default | Refused | Description |\n|---|---|---|---|---|\n"
        ));
        for k in rows {
            md.push_str(&row(k, docs));
        }
    }
    md
}

/// The section a key belongs to (its first segment; `""` at the top level).
pub fn section(path: &str) -> &str {
    path.split_once('.').map_or("", |(s, _)| s)
}

fn row(k: &Key, docs: &SourceDocs) -> String {
    let f = &k.field;
    let mut kind = f.kind.to_string();
    if f.optional && k.defaults.iter().all(Option::is_none) {
        kind.push_str(", optional");
    }
    let mut desc = docs.field(f.owner, f.name).unwrap_or_default().to_string();
    if f.kind == Kind::Table {
        // A table serde does not describe (an internally tagged enum): its type's doc.
        let ty = docs.field_type(f.owner, f.name).unwrap_or_default();
        if let Some(d) = docs.item(ty) {
            desc = format!("{desc} {d}");
        }
    }
    if let Some((option, _)) = OPTION_FIELDS.iter().find(|(_, field)| *field == f.path) {
        desc = format!("{desc} Option: `{option}`.");
    }
    format!(
        "| `{}` | {} | {} | {} | {} |\n",
        f.path,
        kind,
        defaults(&k.defaults),
        refused(&k.refused),
        cell(&plain(desc.trim()))
    )
}

/// One value when every scenario has the same, else one per scenario.
fn defaults(d: &[Option<toml::Value>]) -> String {
    let text = |v: &Option<toml::Value>| match v {
        Some(v) => format!("`{}`", cell(&v.to_string())),
        None => "—".to_string(),
    };
    if d.windows(2).all(|w| w[0] == w[1]) {
        return d.first().map(text).unwrap_or_default();
    }
    Scenario::ALL
        .iter()
        .zip(d)
        .map(|(s, v)| format!("{}: {}", s.name(), text(v)))
        .collect::<Vec<_>>()
        .join("<br>")
}

/// The refused probes, those with the same reason together.
fn refused(r: &[(String, String)]) -> String {
    let mut groups: Vec<(Vec<&str>, &str)> = Vec::new();
    for (probe, reason) in r {
        let reason = reason
            .strip_prefix(&format!("{probe}: "))
            .unwrap_or(reason.as_str());
        match groups.iter_mut().find(|(_, why)| *why == reason) {
            Some((probes, _)) => probes.push(probe),
            None => groups.push((vec![probe], reason)),
        }
    }
    groups
        .iter()
        .map(|(probes, why)| {
            let p: Vec<String> = probes.iter().map(|p| format!("`{p}`")).collect();
            format!("{}: {}", p.join(", "), cell(why))
        })
        .collect::<Vec<_>>()
        .join("<br>")
}

/// Rustdoc's markup as plain Markdown: links to items (`` [`Item`] ``) as
/// code, escaped brackets (`\\[s\\]`) as brackets.
fn plain(doc: &str) -> String {
    let mut out = doc.replace("\\[", "[").replace("\\]", "]");
    while let Some(i) = out.find("[`") {
        let Some(j) = out[i..].find("`]").map(|j| i + j) else {
            break;
        };
        let linked = out[j + 2..].starts_with('(');
        if linked {
            break;
        }
        out.replace_range(j..j + 2, "`");
        out.replace_range(i..i + 2, "`");
    }
    out
}
