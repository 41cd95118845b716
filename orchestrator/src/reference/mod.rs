//! The reference pages generated from the code, committed under
//! docs/reference/: the command line (from the clap definitions, through
//! `clap-markdown`), the config keys and the sweep-spec keys (from the
//! serde definitions and tables that validate them, with the docs of the
//! fields that hold them).
//!
//! `cargo test -p quad-orchestrator reference` fails while a committed page
//! differs from what the code generates; `UPDATE_REFERENCE=1 cargo test -p
//! quad-orchestrator reference` writes the pages anew.

mod config_md;
mod source_docs;
mod sweep_md;

use std::path::{Path, PathBuf};

use clap::CommandFactory;

use crate::cli::Cli;
use source_docs::SourceDocs;

/// The line under every page's title.
const GENERATED: &str = "*Generated from the code by `UPDATE_REFERENCE=1 cargo test -p quad-orchestrator reference`; do not edit by hand (`cargo test -p quad-orchestrator reference` fails until the page is regenerated).*";

/// The workspace's root (the sources the docs are read from).
fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// Every page: its file name under docs/reference/ and its text.
fn pages() -> Vec<(&'static str, String)> {
    let docs = SourceDocs::read(&workspace());
    vec![
        ("cli.md", cli_markdown()),
        ("config.md", config_md::markdown(&docs)),
        ("sweep-spec.md", sweep_md::markdown(&docs)),
    ]
}

/// docs/reference/cli.md: every subcommand but the hidden ones, with its options.
fn cli_markdown() -> String {
    let opts = clap_markdown::MarkdownOptions::new()
        .title("Command-line reference".to_string())
        .show_footer(false);
    let md = clap_markdown::help_markdown_command_custom(&Cli::command(), &opts);
    match md.split_once("\n\n") {
        Some((title, rest)) => format!("{title}\n\n{GENERATED}\n\n{rest}"),
        None => md,
    }
}

/// Text for one table cell: one line, `|` escaped.
fn cell(s: &str) -> String {
    s.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace('|', "\\|")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first line where `a` and `b` differ, for a readable failure.
    fn first_difference(a: &str, b: &str) -> String {
        let (mut la, mut lb) = (a.lines(), b.lines());
        for n in 1.. {
            match (la.next(), lb.next()) {
                (None, None) => break,
                (x, y) if x == y => continue,
                (x, y) => return format!("line {n}:\n  committed: {x:?}\n  generated: {y:?}"),
            }
        }
        "only in the line endings".into()
    }

    #[test]
    fn the_committed_reference_is_what_the_code_generates() {
        let dir = workspace().join("docs").join("reference");
        let update = std::env::var_os("UPDATE_REFERENCE").is_some();
        for (name, text) in pages() {
            let path = dir.join(name);
            if update {
                std::fs::create_dir_all(&dir).expect("docs/reference");
                std::fs::write(&path, &text).expect("write the page");
                continue;
            }
            let committed = std::fs::read_to_string(&path).unwrap_or_default();
            assert!(
                committed == text,
                "docs/reference/{name} is not what the code generates ({}); \
                 regenerate it: UPDATE_REFERENCE=1 cargo test -p quad-orchestrator reference",
                first_difference(&committed, &text)
            );
        }
    }

    #[test]
    fn every_config_key_has_a_description() {
        let docs = SourceDocs::read(&workspace());
        for k in quad_flight::config::keys::config_keys() {
            let f = &k.field;
            assert!(
                docs.field(f.owner, f.name).is_some(),
                "config key {} ({}::{}) has no doc comment",
                f.path,
                f.owner,
                f.name
            );
        }
    }

    #[test]
    fn the_cli_page_lists_every_visible_subcommand() {
        let md = cli_markdown();
        for sc in Cli::command().get_subcommands() {
            let heading = format!("## `orchestrator {}`", sc.get_name());
            assert_eq!(md.contains(&heading), !sc.is_hide_set(), "{heading}");
        }
    }
}
