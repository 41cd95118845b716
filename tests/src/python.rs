//! The Python the end-to-end tests run: the project's virtual environment
//! with the `quadpipe` SDK and the readers of the field (`mcap`, `pyarrow`,
//! `hdrhistogram`, `junitparser`: tests/python/requirements.txt) installed,
//! as the README's test command sets it up.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The one command that makes the environment, from the workspace root.
pub const SETUP: &str = "python3 -m venv .venv && \
    .venv/bin/pip install -e 'python[test]' -r tests/python/requirements.txt";

/// `QUADPIPE_PYTHON` when set, else `<workspace>/.venv/bin/python`.
///
/// # Panics
/// When neither exists: the test cannot run, and says how to make it run
/// (a silent skip would turn CI green without testing anything).
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("QUADPIPE_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = crate::workspace_root().join(".venv/bin/python");
    assert!(
        venv.exists(),
        "no Python environment for the tests at {}: run `{SETUP}` in the workspace root \
         (or point QUADPIPE_PYTHON at a python with both installed)",
        venv.display()
    );
    venv
}

/// Run `python -c SCRIPT ARGS...` and return its output (status not checked).
pub fn run_script(script: &str, args: &[&str]) -> Output {
    Command::new(python())
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("start the test Python")
}
