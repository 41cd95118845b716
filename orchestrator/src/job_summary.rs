//! The CI job summary: GitHub Actions shows the Markdown appended to the
//! file `GITHUB_STEP_SUMMARY` names on the job's page.

use std::path::Path;

/// Append `md` to the CI job summary when `GITHUB_STEP_SUMMARY` names a
/// file (GitHub Actions); a failure to write it is a warning.
pub fn append(md: &str) {
    let Some(path) = std::env::var_os("GITHUB_STEP_SUMMARY") else {
        return;
    };
    let path = Path::new(&path);
    let written = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .and_then(|mut f| std::io::Write::write_all(&mut f, format!("{md}\n").as_bytes()));
    if let Err(e) = written {
        eprintln!(
            "warning: cannot append to GITHUB_STEP_SUMMARY {}: {e}",
            path.display()
        );
    }
}
