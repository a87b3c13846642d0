//! The cores this process may run on, and a wait that spins before it sleeps.
//!
//! Waking a sleeping thread costs an interrupt to its core, dearer on a virtual machine than
//! on bare metal, and can take as long as the work it waits for. A thread that waits for
//! another's result soon spins for it first, for [`spin_limit`]: a bound taken from this
//! machine's own wake-up, measured once.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The cores this process may run on.
pub fn cores() -> usize {
    // Asked once: the standard library reads the affinity mask and the cgroup's quota files
    // each time, and acting asks on every step.
    static CORES: OnceLock<usize> = OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Spin bounds below this are not worth a measurement's noise; above it a spinning thread
/// takes more from the machine than a wake-up costs anywhere we know of.
const SPIN_FLOOR: Duration = Duration::from_micros(20);
const SPIN_CEILING: Duration = Duration::from_millis(1);

/// How long a thread waiting for another spins before it sleeps: `NAVRL_SPIN_US` if set,
/// else twice the median wake-up of a sleeping thread on this machine (measured once, at
/// first use: `measured_wake_up`'s hand-offs a millisecond apart), within 20 us - 1 ms. Zero
/// on one core, where the spinning thread would only keep the one it waits for from running.
pub fn spin_limit() -> Duration {
    static LIMIT: OnceLock<Duration> = OnceLock::new();
    *LIMIT.get_or_init(|| {
        if cores() < 2 {
            return Duration::ZERO;
        }
        let set = std::env::var("NAVRL_SPIN_US").ok();
        if let Some(us) = set.as_deref().and_then(|v| v.trim().parse::<u64>().ok()) {
            return Duration::from_micros(us);
        }
        if let Some(v) = set {
            tracing::warn!("NAVRL_SPIN_US={v:?} is not a number of microseconds: measuring");
        }
        let limit = measured_wake_up().map_or(SPIN_CEILING / 5, |w| {
            (2 * w).clamp(SPIN_FLOOR, SPIN_CEILING)
        });
        tracing::debug!("waits spin up to {limit:?} before they sleep");
        limit
    })
}

/// The median time from `unpark` to the parked thread running, over a few hand-offs that
/// each let the other thread fall asleep first; `None` if no thread could be started.
fn measured_wake_up() -> Option<Duration> {
    const ROUNDS: usize = 15;
    let sent: Arc<Mutex<Option<Instant>>> = Arc::new(Mutex::new(None));
    let woke = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel();
    let sleeper = {
        let (sent, woke) = (sent.clone(), woke.clone());
        std::thread::Builder::new()
            .name("navrl-wake-probe".into())
            .spawn(move || {
                for _ in 0..ROUNDS {
                    // `park` may return early: only a round's flag ends the wait.
                    while !woke.swap(false, Ordering::Acquire) {
                        std::thread::park();
                    }
                    let t = sent.lock().unwrap_or_else(|e| e.into_inner()).take();
                    if tx.send(t.map(|t| t.elapsed())).is_err() {
                        return;
                    }
                }
            })
            .ok()?
    };
    let mut waits = Vec::with_capacity(ROUNDS);
    for _ in 0..ROUNDS {
        // Long enough for the sleeper's core to go idle, as a waiting thread's does.
        std::thread::sleep(Duration::from_millis(1));
        *sent.lock().unwrap_or_else(|e| e.into_inner()) = Some(Instant::now());
        woke.store(true, Ordering::Release);
        sleeper.thread().unpark();
        waits.push(rx.recv().ok().flatten()?);
    }
    sleeper.join().ok()?;
    waits.sort();
    Some(waits[ROUNDS / 2])
}

/// Spins up to [`spin_limit`] for `ready` to hold; whether it held. A caller that gets
/// `false` sleeps until it does.
pub fn spin_until(ready: impl FnMut() -> bool) -> bool {
    spin_for(spin_limit(), ready)
}

/// [`spin_until`] with a limit of its own.
pub fn spin_for(limit: Duration, mut ready: impl FnMut() -> bool) -> bool {
    if cores() < 2 {
        return ready();
    }
    let start = Instant::now();
    while start.elapsed() <= limit {
        if ready() {
            return true;
        }
        std::hint::spin_loop();
    }
    ready()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spin_bound_comes_from_a_measured_wake_up() {
        let w = measured_wake_up().expect("a thread to measure with");
        assert!(w > Duration::ZERO && w < Duration::from_secs(1), "{w:?}");
        let limit = spin_limit();
        if cores() < 2 {
            assert_eq!(limit, Duration::ZERO);
        } else if std::env::var_os("NAVRL_SPIN_US").is_none() {
            assert!((SPIN_FLOOR..=SPIN_CEILING).contains(&limit), "{limit:?}");
        }
    }
}
