//! SIGINT and SIGTERM: which one stopped a command, so that every command
//! a signal stops exits with `128 + signal` (130 for SIGINT, 143 for
//! SIGTERM), as shells and batch schedulers expect of a process stopped by
//! a signal. The handler only records the signal, then hands it on to the
//! handler that was there before (iceoryx2's, for the commands that run its
//! nodes: their stop depends on it).
//!
//! A sweep sees [`STOP`], starts no new run and writes what is done;
//! `launch` and `live` stop through iceoryx2's termination check and ask
//! [`caught`] which signal it was. The commands that catch nothing (`sim`,
//! `compare`, ...) end by the signal itself, which a shell reports as the
//! same `128 + signal`.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicUsize, Ordering};

/// Set by the first SIGINT or SIGTERM.
pub static STOP: AtomicBool = AtomicBool::new(false);
/// The signal that set [`STOP`].
static SIGNAL: AtomicI32 = AtomicI32::new(0);
/// The handlers that were installed before ours, as `sa_sigaction`
/// values, for SIGINT and SIGTERM (0: the default action, 1: ignored).
static BEFORE: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];
/// The signals [`BEFORE`] is indexed by.
const STOP_SIGNALS: [libc::c_int; 2] = [libc::SIGINT, libc::SIGTERM];

extern "C" fn on_signal(sig: libc::c_int) {
    // Only async-signal-safe work here: atomic loads and stores, and the
    // previous handler, itself a signal handler.
    SIGNAL.store(sig, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
    let Some(i) = STOP_SIGNALS.iter().position(|s| *s == sig) else {
        return;
    };
    let before = BEFORE[i].load(Ordering::SeqCst);
    if before != libc::SIG_DFL && before != libc::SIG_IGN {
        // SAFETY: `before` is the `sa_sigaction` of a plain handler (no
        // SA_SIGINFO: see `catch_stop`), a valid `extern "C" fn(c_int)`.
        let handler: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(before) };
        handler(sig);
    }
}

/// Catch SIGINT and SIGTERM from now on, handing each on to the handler
/// installed before (a second one is caught too: the command is already
/// stopping).
pub fn catch_stop() -> std::io::Result<()> {
    for (i, sig) in STOP_SIGNALS.into_iter().enumerate() {
        // SAFETY: a zeroed sigaction with a handler that only stores atomics
        // and calls the previous handler; `old` is written by the kernel.
        let (rc, old) = unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            let mut old: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            sa.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut sa.sa_mask);
            let rc = libc::sigaction(sig, &sa, &mut old);
            (rc, old)
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let ours = on_signal as extern "C" fn(libc::c_int) as usize;
        // A handler taking siginfo cannot be called as a plain one: keep
        // its signal recorded only (none is installed in this process).
        let plain = old.sa_flags & libc::SA_SIGINFO == 0;
        if old.sa_sigaction != ours && plain {
            BEFORE[i].store(old.sa_sigaction, Ordering::SeqCst);
        }
    }
    Ok(())
}

/// [`catch_stop`] for a command that runs iceoryx2 nodes. iceoryx2
/// installs its own SIGINT/SIGTERM handler at its first termination check,
/// replacing whatever was there: have it installed now, so that ours comes
/// after it and hands every signal on to it.
pub fn catch_stop_over_iceoryx2() -> std::io::Result<()> {
    // Installs iceoryx2's handlers (once per process); at start-up no
    // signal is pending, so the one this reads and clears is none.
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    catch_stop()
}

/// The signal that stopped the command, if any (e.g. `libc::SIGTERM`).
pub fn caught() -> Option<i32> {
    STOP.load(Ordering::SeqCst)
        .then(|| SIGNAL.load(Ordering::SeqCst))
}

/// The exit code of a process stopped by `signal`: `128 + signal`.
pub fn exit_code(signal: i32) -> u8 {
    (128 + signal.clamp(1, 127)) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signal_is_recorded_and_handed_on() {
        static HANDED_ON: AtomicI32 = AtomicI32::new(0);
        extern "C" fn before(sig: libc::c_int) {
            HANDED_ON.store(sig, Ordering::SeqCst);
        }
        // SAFETY: installs a handler that only stores an atomic.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = before as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            assert_eq!(libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut()), 0);
        }
        catch_stop().expect("installed");
        assert_eq!(caught(), None);
        // SAFETY: raising a signal this process handles.
        assert_eq!(unsafe { libc::raise(libc::SIGTERM) }, 0);
        assert_eq!(caught(), Some(libc::SIGTERM));
        assert_eq!(HANDED_ON.load(Ordering::SeqCst), libc::SIGTERM);
        assert_eq!(exit_code(libc::SIGTERM), 143);
        assert_eq!(exit_code(libc::SIGINT), 130);
    }
}
