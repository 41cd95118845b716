//! Helpers about the host the orchestrator and the stages need: pinning to
//! a core, saving and restoring the affinity mask, finding processes by
//! their command line, telling whether a process is alive.

/// Pin the calling thread (the whole single-threaded process) to `core`.
/// Cores are numbered as the machine has them online, whatever affinity
/// mask this process inherited.
pub fn pin_to_core(core: usize) -> Result<(), PinError> {
    // SAFETY: sysconf has no preconditions.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if online > 0 && core >= online as usize {
        return Err(PinError::NoSuchCore {
            core,
            online: online as usize,
        });
    }
    if core_affinity::set_for_current(core_affinity::CoreId { id: core }) {
        Ok(())
    } else {
        Err(PinError::Refused { core })
    }
}

/// Why [`pin_to_core`] failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PinError {
    /// The core is not one of this machine's online cores.
    #[error("core {core} does not exist (this machine has {online})")]
    NoSuchCore {
        /// The core asked for.
        core: usize,
        /// How many cores are online.
        online: usize,
    },
    /// The kernel refused the affinity (e.g. the core is outside the
    /// process's cpuset).
    #[error("cannot pin to core {core}")]
    Refused {
        /// The core asked for.
        core: usize,
    },
}

/// The calling thread's affinity mask, to restore later with [`set_affinity`].
pub fn affinity() -> libc::cpu_set_t {
    // SAFETY: sched_getaffinity fills the set we own.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set);
        set
    }
}

/// Restore an affinity mask saved with [`affinity`].
pub fn set_affinity(set: &libc::cpu_set_t) {
    // SAFETY: sched_setaffinity with a mask obtained from sched_getaffinity.
    unsafe {
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set);
    }
}

/// `(pid, command line)` of every process, other than this one, whose
/// command line mentions `needle` (e.g. a run id: stages get it as `--run-id`).
pub fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let me = std::process::id();
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if pid == me {
                continue;
            }
            if let Ok(c) = std::fs::read(e.path().join("cmdline")) {
                let cmd = String::from_utf8_lossy(&c).replace('\0', " ");
                if cmd.contains(needle) {
                    v.push((pid, cmd));
                }
            }
        }
    }
    v
}

/// Whether process `pid` exists (a zombie counts as gone: it runs no code).
pub fn process_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // Field 3, after the parenthesised command name, is the state.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}
