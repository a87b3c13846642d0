//! Ctrl-C: the first one asks long work to save and stop; a second one exits at once. In
//! flight every Ctrl-C only asks to stop: the loop lands the drone, then the process exits, and
//! a drone must never be left without a pilot.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use signal_hook::consts::SIGINT;
use signal_hook::{flag, SigId};

struct Flags {
    /// Set by the first Ctrl-C (or `request`): work saves and stops.
    stop: Arc<AtomicBool>,
    /// Set by the first Ctrl-C: the next one exits with 130.
    armed: Arc<AtomicBool>,
    /// The registration that arms the exit; removed in flight.
    arming: Mutex<Option<SigId>>,
}

fn flags() -> &'static Flags {
    static FLAGS: OnceLock<Flags> = OnceLock::new();
    FLAGS.get_or_init(|| {
        let (stop, armed) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        // Actions run in the order registered: the exit checks `armed` before this press sets it.
        let registered = flag::register_conditional_shutdown(SIGINT, 130, armed.clone())
            .and_then(|_| flag::register(SIGINT, stop.clone()))
            .and_then(|_| flag::register(SIGINT, armed.clone()));
        let arming = match registered {
            Ok(id) => Some(id),
            Err(e) => {
                tracing::warn!("Ctrl-C handler not installed: {e}");
                None
            }
        };
        Flags {
            stop,
            armed,
            arming: Mutex::new(arming),
        }
    })
}

/// Installs the handler (idempotent).
pub fn install() {
    flags();
}

/// As [`install`], but every Ctrl-C only asks to stop (the flight loop lands, then exits).
pub fn install_for_flight() {
    let f = flags();
    if let Some(id) = f.arming.lock().ok().and_then(|mut a| a.take()) {
        signal_hook::low_level::unregister(id);
    }
    f.armed.store(false, Ordering::SeqCst);
}

pub fn requested() -> bool {
    flags().stop.load(Ordering::SeqCst)
}

/// For tests: behave as if Ctrl-C had been pressed.
pub fn request() {
    flags().stop.store(true, Ordering::SeqCst);
}

pub fn clear() {
    let f = flags();
    f.stop.store(false, Ordering::SeqCst);
    f.armed.store(false, Ordering::SeqCst);
}
