//! The cores this process may run on, a wait that spins before it sleeps, and a pass over
//! items shared by the threads of a rayon pool.
//!
//! Waking a sleeping thread costs an interrupt to its core: tens of microseconds on bare
//! metal, up to a few hundred on a virtual machine, as long as a view takes to draw. A thread
//! that waits for another's result soon spins for it first, for [`spin_limit`]: a bound taken
//! from this machine's own wake-up, measured once.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use anyhow::Result;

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
/// else twice the median wake-up of a sleeping thread on this machine (measured once, about
/// 20 ms at first use), within 20 us - 1 ms. Zero on one core, where the spinning thread
/// would only keep the one it waits for from running.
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
fn spin_for(limit: Duration, mut ready: impl FnMut() -> bool) -> bool {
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

/// Runs `f` on every item, each once, and gives the first error one returned.
///
/// With `parallel`, and more than one thread in the current rayon pool (the global one for a
/// thread outside any pool), every thread of the pool takes the next untaken item until none
/// is left (one at a time, so the threads end within an item of each other whatever each item
/// costs); the one that forked then spins for the items still running, up to twice the
/// longest item it ran itself plus [`spin_limit`], before rayon's join sleeps. A caller inside
/// the pool is one of those threads; a caller outside it waits in rayon's join, asleep, while
/// the pool's threads run the pass (rayon hands work from outside to its own threads). That
/// keeps the pass free of allocation. Otherwise the items run in order on the caller, the pool
/// untouched, and the first error stops them. A panic in an item is raised here once every
/// thread has left the items.
pub fn spread<T: Send>(
    items: &mut [T],
    parallel: bool,
    f: impl Fn(usize, &mut T) -> Result<()> + Sync,
) -> Result<()> {
    let n = items.len();
    let helpers = rayon::current_num_threads().min(n).saturating_sub(1);
    if !parallel || helpers == 0 {
        return items.iter_mut().enumerate().try_for_each(|(i, x)| f(i, x));
    }
    let shared = Shared {
        items: items.as_mut_ptr(),
        n,
        next: AtomicUsize::new(0),
        unfinished: AtomicUsize::new(n),
        failed: Mutex::new(None),
    };
    shared.fan(&f, helpers);
    let failed = shared
        .failed
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take();
    failed.map_or(Ok(()), Err)
}

struct Shared<T> {
    items: *mut T,
    n: usize,
    next: AtomicUsize,
    unfinished: AtomicUsize,
    failed: Mutex<Option<anyhow::Error>>,
}

// SAFETY: the items are `Send` and `work` hands each index to one thread only, so no item is
// reached from two threads; the rest is atomics and a mutex.
unsafe impl<T: Send> Sync for Shared<T> {}

impl<T: Send> Shared<T> {
    /// The caller's part and `helpers` jobs other threads may take, forked with `rayon::join`
    /// (its jobs live on the stack: a pass allocates nothing).
    fn fan(&self, f: &(impl Fn(usize, &mut T) -> Result<()> + Sync), helpers: usize) {
        if helpers == 0 {
            let longest = self.work(f);
            // Before join's own wait, which sleeps: a helper's last item started before the
            // caller found none left, so it ends within about an item's time.
            spin_for(spin_limit() + 2 * longest, || {
                self.unfinished.load(Ordering::Acquire) == 0
            });
            return;
        }
        rayon::join(
            || self.fan(f, helpers - 1),
            || {
                self.work(f);
            },
        );
    }

    /// Runs untaken items until none is left; the longest one's time.
    fn work(&self, f: &(impl Fn(usize, &mut T) -> Result<()> + Sync)) -> Duration {
        let mut longest = Duration::ZERO;
        loop {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            if i >= self.n {
                return longest;
            }
            let start = Instant::now();
            // SAFETY: `fetch_add` gives index i to this thread alone, i < n is inside the
            // slice, and every `work` runs inside `fan`'s joins, which `spread` (holding the
            // slice's borrow) returns from only once both sides of each have ended, on a
            // panic too.
            let item = unsafe { &mut *self.items.add(i) };
            if let Err(e) = f(i, item) {
                self.failed
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .get_or_insert(e);
            }
            self.unfinished.fetch_sub(1, Ordering::Release);
            longest = longest.max(start.elapsed());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a pool")
    }

    #[test]
    fn every_item_runs_once_with_its_own_index_on_any_pool() {
        for threads in [1, 2, 4] {
            for parallel in [false, true] {
                let mut items: Vec<(usize, u32)> = (0..37).map(|i| (i, 0)).collect();
                pool(threads)
                    .install(|| {
                        spread(&mut items, parallel, |i, (own, runs)| {
                            assert_eq!(i, *own, "the item's own index");
                            *runs += 1;
                            Ok(())
                        })
                    })
                    .expect("no item failed");
                assert!(items.iter().all(|&(_, runs)| runs == 1), "{items:?}");
            }
        }
    }

    #[test]
    fn items_of_uneven_cost_spread_over_the_threads() {
        // Two threads, items that sleep; the first waits (boundedly) until another item has
        // started, so however late a loaded machine runs the helper, both threads take some.
        let started = AtomicUsize::new(0);
        let mut items: Vec<Option<std::thread::ThreadId>> = vec![None; 8];
        pool(2)
            .install(|| {
                spread(&mut items, true, |i, who| {
                    started.fetch_add(1, Ordering::SeqCst);
                    let t0 = Instant::now();
                    while i == 0 && started.load(Ordering::SeqCst) < 2 {
                        assert!(t0.elapsed() < Duration::from_secs(30), "no helper came");
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    std::thread::sleep(Duration::from_millis(if i % 3 == 0 { 30 } else { 10 }));
                    *who = Some(std::thread::current().id());
                    Ok(())
                })
            })
            .expect("no item failed");
        let mut threads: Vec<_> = items.iter().flatten().collect();
        threads.sort_by_key(|t| format!("{t:?}"));
        threads.dedup();
        assert_eq!(items.iter().flatten().count(), 8);
        assert_eq!(threads.len(), 2, "both threads took items");
    }

    #[test]
    fn an_item_error_is_returned_after_the_others_ran() {
        let mut items = vec![0u8; 16];
        let out = pool(2).install(|| {
            spread(&mut items, true, |i, x| {
                *x = 1;
                anyhow::ensure!(i != 5, "item 5 failed");
                Ok(())
            })
        });
        let e = out.expect_err("item 5's error");
        assert!(e.to_string().contains("item 5"), "{e}");
        assert!(items.iter().all(|&x| x == 1), "every item ran");
        let mut serial = vec![0u8; 16];
        let out = spread(&mut serial, false, |i, x| {
            anyhow::ensure!(i != 5, "item 5 failed");
            *x = 1;
            Ok(())
        });
        assert!(out.is_err());
        assert_eq!(
            serial.iter().filter(|&&x| x == 1).count(),
            5,
            "serial stops at it"
        );
    }

    #[test]
    fn a_panic_in_an_item_is_raised_by_spread() {
        for panicking in [0, 7] {
            let mut items = vec![0u8; 8];
            let out = pool(2).install(|| {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    spread(&mut items, true, |i, x| {
                        std::thread::sleep(Duration::from_millis(5));
                        assert_ne!(i, panicking, "item {i} panics");
                        *x = 1;
                        Ok(())
                    })
                }))
            });
            assert!(out.is_err(), "item {panicking}'s panic reached the caller");
            assert_eq!(items[panicking], 0);
        }
    }

    /// Which threads run a pass: the pool's, with a caller inside it among them; a caller
    /// outside any pool takes no item (rayon runs work from outside on its own threads), as
    /// the doc of `spread` says.
    #[test]
    fn a_pass_runs_on_the_pools_threads() {
        let p = pool(2);
        let workers: Vec<_> = p.broadcast(|_| std::thread::current().id());
        let outside = std::thread::current().id();
        let run = |items: &mut Vec<Option<std::thread::ThreadId>>| {
            spread(items, true, |_, who| {
                std::thread::sleep(Duration::from_millis(5));
                *who = Some(std::thread::current().id());
                Ok(())
            })
            .expect("no item failed")
        };
        let mut inside = vec![None; 6];
        p.install(|| run(&mut inside));
        assert!(inside.iter().flatten().all(|t| workers.contains(t)));
        let mut global = vec![None; 6];
        run(&mut global);
        assert_eq!(global.iter().flatten().count(), 6);
        assert!(!global.contains(&Some(outside)), "the caller took an item");
    }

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

    #[test]
    fn a_caller_outside_any_pool_spreads_over_the_global_one() {
        let mut items = vec![0u64; 64];
        spread(&mut items, true, |i, x| {
            *x = i as u64 * 3;
            Ok(())
        })
        .expect("no item failed");
        assert!(items.iter().enumerate().all(|(i, &x)| x == i as u64 * 3));
    }
}
