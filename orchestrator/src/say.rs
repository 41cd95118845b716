//! Printing to stdout that survives a closed pipe (`orchestrator sim | head`).

/// Set once stdout turned out closed (`orchestrator sim | head`): nothing more is printed.
static STDOUT_CLOSED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Print to stdout; a closed pipe ends the printing quietly instead of
/// panicking (the run itself goes on and its files are written). Use
/// through [`say!`](crate::say).
pub fn say_fmt(args: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    use std::sync::atomic::Ordering;
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut o = std::io::stdout().lock();
    if o.write_fmt(args).and_then(|_| o.write_all(b"\n")).is_err() {
        // EPIPE or any other failure of stdout: stop printing, keep running.
        STDOUT_CLOSED.store(true, Ordering::Relaxed);
    }
}

/// `println!` that stops quietly on a closed stdout (see [`say_fmt`]).
#[macro_export]
macro_rules! say {
    () => { $crate::say::say_fmt(format_args!("")) };
    ($($arg:tt)*) => { $crate::say::say_fmt(format_args!($($arg)*)) };
}
