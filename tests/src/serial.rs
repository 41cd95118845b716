//! Who may run beside whom. Most end-to-end tests run side by side; the few
//! that measure how fast something is noticed (a killed stage within 100 ms,
//! a hung one at its deadline) need the machine to themselves: on two cores a
//! pipeline beside a busy test was seen to notice a dead stage only after
//! 0.5 s.
//!
//! The rule is a readers-writer lock on one file of the machine (in its
//! temporary folder, not the target folder: two checkouts testing at once
//! share the cores too), taken with `flock(2)`, so it holds across threads
//! (`cargo test`) and across processes (`cargo nextest`, one process per
//! test, or another checkout's suite) alike:
//! [`shared`] for ordinary tests, [`exclusive`] for timing-sensitive ones.
//! The kernel drops the lock when the holder exits, even when it panics or
//! is killed, so a failed test never blocks the others.

use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use std::path::PathBuf;

/// Holds the lock until dropped.
#[must_use = "the lock is released when the guard is dropped"]
pub struct Guard {
    _file: File,
}

fn lock_path() -> PathBuf {
    std::env::temp_dir().join("quadpipe-e2e-tests.lock")
}

fn lock(kind: libc::c_int) -> Guard {
    lock_file(&lock_path(), kind)
}

fn lock_file(path: &std::path::Path, kind: libc::c_int) -> Guard {
    // Each guard opens its own file description: flock locks belong to the
    // open file description, so two guards in one process exclude each other.
    let file = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(path)
        .unwrap_or_else(|e| panic!("cannot open the test lock {}: {e}", path.display()));
    loop {
        // SAFETY: flock on a descriptor this function owns.
        let r = unsafe { libc::flock(file.as_raw_fd(), kind) };
        if r == 0 {
            return Guard { _file: file };
        }
        let err = std::io::Error::last_os_error();
        assert!(
            err.kind() == std::io::ErrorKind::Interrupted,
            "flock {}: {err}",
            path.display()
        );
    }
}

/// For an ordinary test: runs beside other ordinary tests, never beside an
/// [`exclusive`] one.
pub fn shared() -> Guard {
    lock(libc::LOCK_SH)
}

/// For a timing-sensitive test: waits until no other end-to-end test runs,
/// and keeps them out until dropped.
pub fn exclusive() -> Guard {
    lock(libc::LOCK_EX)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::Duration;

    #[test]
    fn exclusive_waits_for_shared_and_shared_for_exclusive() {
        // A lock file of its own: this test must neither wait for the
        // end-to-end tests running beside it nor hold them up.
        let dir = crate::out_dir("serial-self-test");
        let path = dir.join("lock");
        let a = lock_file(&path, libc::LOCK_SH);
        let b = lock_file(&path, libc::LOCK_SH); // two shared holders at once
        let got = Arc::new(AtomicBool::new(false));
        let g = got.clone();
        let p = path.clone();
        let t = std::thread::spawn(move || {
            let _x = lock_file(&p, libc::LOCK_EX);
            g.store(true, Ordering::SeqCst);
        });
        std::thread::sleep(Duration::from_millis(100));
        assert!(
            !got.load(Ordering::SeqCst),
            "exclusive taken while shared held"
        );
        drop(a);
        drop(b);
        t.join().expect("exclusive holder");
        assert!(got.load(Ordering::SeqCst));
    }
}
