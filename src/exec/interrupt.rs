//! Ctrl-C (SIGINT) and SIGTERM (a job's time limit): while a driver waits on its Slurm jobs,
//! the signal is noted and the wait cancels the jobs (or leaves them, `--detach`) and exits;
//! at any other time the process removes its folder locks and ends as the signal ends it.
//! A signal the process was started ignoring (a background job's SIGINT) stays ignored.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// Whether a wait on jobs is in progress (the signal is then the wait's to handle).
static WAITING: AtomicBool = AtomicBool::new(false);
/// The signal received during a wait (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

#[cfg(unix)]
extern "C" fn on_signal(sig: libc::c_int) {
    if WAITING.load(Ordering::SeqCst) {
        SIGNAL.store(sig, Ordering::SeqCst);
    } else {
        // Async-signal-safe: unlink the locks, back to the default action, raised again.
        crate::output::safe::release_held_locks();
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            libc::raise(sig);
        }
    }
}

/// Installs the handler of SIGINT and SIGTERM (once per process is enough).
pub fn install() {
    #[cfg(unix)]
    unsafe {
        let h = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        for sig in [libc::SIGINT, libc::SIGTERM] {
            if libc::signal(sig, h) == libc::SIG_IGN {
                libc::signal(sig, libc::SIG_IGN);
            }
        }
    }
}

/// Marks the start (true) or end (false) of a wait on jobs.
pub fn waiting(on: bool) {
    WAITING.store(on, Ordering::SeqCst);
}

/// The signal received during the wait, if any (SIGINT 2, SIGTERM 15).
pub fn received() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}
