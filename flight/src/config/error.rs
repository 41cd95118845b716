//! Why a config could not be loaded. Every variant's `Display` is the one
//! line the user sees; `main` maps every one of them to exit code 2.

use std::path::PathBuf;

use quad_common::ConfigError;

/// A config that could not be read, merged, deserialised or validated.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The `--config` file could not be read.
    #[error("cannot read config file {}: {err}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why it could not be read.
        #[source]
        err: std::io::Error,
    },
    /// The `--config` file is not TOML.
    #[error("config file {} is not valid TOML: {}", path.display(), one_line(msg))]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message.
        msg: String,
    },
    /// A `--set KEY=VALUE` argument that is not one, or whose key cannot be set.
    #[error("bad --set `{arg}`: {msg}")]
    Set {
        /// The argument as given.
        arg: String,
        /// What is wrong with it.
        msg: String,
    },
    /// A command-line option that needs another one (e.g. `--swap-controller-at` without `--to`).
    #[error("bad {option}: {msg}")]
    Option {
        /// The option, e.g. `--swap-controller-at`.
        option: String,
        /// What it needs.
        msg: String,
    },
    /// A value refused by deserialisation or validation, named by its dotted path.
    #[error(transparent)]
    Field(#[from] ConfigError),
}

/// Collapse a multi-line message (toml's, serde's) into one line.
pub fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
