//! Ctrl-C: the first one asks long work to save and stop; a second one exits at once.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static HITS: AtomicUsize = AtomicUsize::new(0);

extern "C" fn on_sigint(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
    if HITS.fetch_add(1, Ordering::SeqCst) >= 1 {
        // SAFETY: _exit is async-signal-safe.
        unsafe { libc::_exit(130) };
    }
}

/// Installs the handler (idempotent).
pub fn install() {
    // SAFETY: the handler only touches atomics and calls _exit, both async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_sigint as *const () as libc::sighandler_t);
    }
}

pub fn requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// For tests: behave as if Ctrl-C had been pressed.
pub fn request() {
    STOP.store(true, Ordering::SeqCst);
}

pub fn clear() {
    STOP.store(false, Ordering::SeqCst);
    HITS.store(0, Ordering::SeqCst);
}
