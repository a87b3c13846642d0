//! The cores this process may run on, a wait that spins before it sleeps, and a pass over
//! items that the calling thread shares with rayon's.
//!
//! On a virtual machine an idle virtual core takes 50-150 us (up to 400) to wake, against a
//! 227 px view's 240 us: a fork-join whose threads fall asleep between and within passes
//! loses a view's time a pass to wake-ups. [`spread`] keeps the caller working and has it spin
//! for the last items instead of sleeping in a join.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use anyhow::Result;

/// The cores this process may run on.
pub fn cores() -> usize {
    // Asked once: the standard library reads the affinity mask and the cgroup's quota files
    // each time, and acting asks on every step.
    static CORES: OnceLock<usize> = OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// How long a thread waiting for another spins before it sleeps: longer than a wake-up (on a
/// virtual machine an interrupt to an idle virtual core took 50-150 us), short against
/// anything else a step waits for (a probe's launch, a checkpoint).
const SPIN: Duration = Duration::from_micros(200);

/// Spins up to `SPIN` (200 us) for `ready` to hold, where there is a core to spin on (on one
/// core the spinning thread would only keep the one it waits for from running); whether it
/// held. A caller that gets `false` sleeps until it does.
pub fn spin_until(ready: impl FnMut() -> bool) -> bool {
    spin_for(SPIN, ready)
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
/// With `parallel`, and more than one thread in the current rayon pool, the caller and a job
/// per other thread take the next untaken item until none is left (one at a time, so the
/// threads end within an item of each other whatever each item costs), then the caller spins
/// for the items still running: up to twice the longest item it ran itself, plus
/// [`spin_until`]'s 200 us. Otherwise the items run in order on the caller, the pool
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
            spin_for(SPIN + 2 * longest, || {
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
        // Two threads, items that sleep: the caller cannot run them all before the helper
        // starts, so both threads take some.
        let mut items: Vec<Option<std::thread::ThreadId>> = vec![None; 8];
        pool(2)
            .install(|| {
                spread(&mut items, true, |i, who| {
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
