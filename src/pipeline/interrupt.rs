//! Ctrl-C: the first one asks long work to save and stop; a second one exits at once.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static HITS: AtomicUsize = AtomicUsize::new(0);
/// In flight a second Ctrl-C must not kill the process: the drone would be left without a pilot.
static IN_FLIGHT: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
    if HITS.fetch_add(1, Ordering::SeqCst) >= 1 && !IN_FLIGHT.load(Ordering::SeqCst) {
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

/// As [`install`], but every Ctrl-C only asks to stop (the flight loop lands, then exits).
pub fn install_for_flight() {
    IN_FLIGHT.store(true, Ordering::SeqCst);
    install();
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
