//! The doc comments of the workspace's types and their fields, read from
//! the sources: what the reference says of each config key is the doc of
//! the field that holds it (serde does not carry docs).

use std::collections::HashMap;
use std::path::Path;

/// A field's doc and declared type, by `(type, field)`; a type's own doc by `(type, "")`.
#[derive(Debug, Default)]
pub struct SourceDocs {
    docs: HashMap<(String, String), (String, String)>,
}

/// Types that deserialize through another one (`#[serde(from = ...)]`)
/// take their docs from the type they build.
const BUILT_FROM: [(&str, &str); 2] = [
    ("SmcConfigDe", "SmcConfig"),
    ("ChannelPatch", "ChannelGains"),
];

impl SourceDocs {
    /// Read every `*.rs` under `root`'s crates (`*/src/`).
    pub fn read(root: &Path) -> SourceDocs {
        let mut d = SourceDocs::default();
        let mut files = Vec::new();
        for e in std::fs::read_dir(root).expect("workspace root").flatten() {
            let src = e.path().join("src");
            if src.is_dir() {
                rust_files(&src, &mut files);
            }
        }
        files.sort();
        for f in files {
            let text = std::fs::read_to_string(&f).expect("source file");
            d.add(&text);
        }
        d
    }

    /// The doc of field `field` of type `owner` (one line), if any.
    pub fn field(&self, owner: &str, field: &str) -> Option<&str> {
        self.get(owner, field).map(|(doc, _)| doc.as_str())
    }

    /// The declared type of field `field` of `owner` (`Trajectory`).
    pub fn field_type(&self, owner: &str, field: &str) -> Option<&str> {
        self.get(owner, field).map(|(_, ty)| ty.as_str())
    }

    /// The doc of type `name` itself.
    pub fn item(&self, name: &str) -> Option<&str> {
        self.field(name, "")
    }

    fn get(&self, owner: &str, field: &str) -> Option<&(String, String)> {
        let owner = BUILT_FROM
            .iter()
            .find(|(from, _)| *from == owner)
            .map_or(owner, |(_, to)| to);
        self.docs.get(&(owner.to_string(), field.to_string()))
    }

    /// The structs and enums of one file: their docs and their fields'.
    fn add(&mut self, text: &str) {
        let mut doc: Vec<&str> = Vec::new();
        let mut owner: Option<(String, usize)> = None;
        for line in text.lines() {
            let t = line.trim_start();
            let indent = line.len() - t.len();
            if let Some(d) = t.strip_prefix("///") {
                doc.push(d.trim());
                continue;
            }
            if t.starts_with("#[") {
                continue;
            }
            if let Some((_, at)) = &owner {
                if indent == *at && t.starts_with('}') {
                    owner = None;
                } else if let Some((name, ty)) = field_line(t) {
                    let o = owner.as_ref().map(|(o, _)| o.clone()).unwrap_or_default();
                    self.put(&o, name, &doc, ty);
                }
            } else if let Some(name) = item_line(t) {
                self.put(name, "", &doc, "");
                if t.ends_with('{') {
                    owner = Some((name.to_string(), indent));
                }
            }
            doc.clear();
        }
    }

    fn put(&mut self, owner: &str, field: &str, doc: &[&str], ty: &str) {
        let key = (owner.to_string(), field.to_string());
        if doc.is_empty() || self.docs.contains_key(&key) {
            return;
        }
        self.docs.insert(key, (doc.join(" "), ty.to_string()));
    }
}

/// `pub struct Name {` or `enum Name {` (any visibility): `Name`.
fn item_line(t: &str) -> Option<&str> {
    let rest = t
        .strip_prefix("pub ")
        .or_else(|| t.strip_prefix("pub(crate) "))
        .unwrap_or(t);
    let rest = rest
        .strip_prefix("struct ")
        .or_else(|| rest.strip_prefix("enum "))?;
    let end = rest
        .find(|c: char| !c.is_alphanumeric() && c != '_')
        .unwrap_or(rest.len());
    Some(&rest[..end]).filter(|n| !n.is_empty())
}

/// `pub name: Type,` (any visibility): `(name, Type)`.
fn field_line(t: &str) -> Option<(&str, &str)> {
    let rest = t
        .strip_prefix("pub ")
        .or_else(|| t.strip_prefix("pub(crate) "))
        .unwrap_or(t);
    let (name, ty) = rest.split_once(':')?;
    let ok = !name.is_empty() && name.chars().all(|c| c.is_alphanumeric() || c == '_');
    ok.then(|| (name, ty.trim().trim_end_matches(',')))
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).expect("source folder").flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_and_items_are_read_with_their_docs() {
        let mut d = SourceDocs::default();
        d.add(
            "/// A thing.\n#[derive(Debug)]\npub struct Thing {\n    /// Its mass [kg].\n    /// Positive.\n    #[serde(default)]\n    pub mass_kg: f64,\n    hidden: u8,\n}\n\nstruct ChannelGains {\n    /// Slope.\n    lambda: f64,\n}\n",
        );
        assert_eq!(d.item("Thing"), Some("A thing."));
        assert_eq!(
            d.field("Thing", "mass_kg"),
            Some("Its mass [kg]. Positive.")
        );
        assert_eq!(d.field_type("Thing", "mass_kg"), Some("f64"));
        assert_eq!(d.field("Thing", "hidden"), None);
        assert_eq!(d.field("ChannelPatch", "lambda"), Some("Slope."));
    }
}
