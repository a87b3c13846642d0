//! A pass over items shared by the threads of a rayon pool (the simulator's drones and
//! views), under the forking thread's vector cap. The cores and the spin waits are the
//! kernels crate's ([`navrl_kernels::parallel`]), re-exported here.

// `spread` hands each thread its own items through a raw pointer, so a pass allocates nothing.
#![allow(unsafe_code)]

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::Result;
use navrl_kernels::parallel::spin_for;
pub use navrl_kernels::parallel::{cores, spin_limit, spin_until};
use navrl_kernels::simd;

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
        cap: simd::thread_cap(),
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
    /// The caller's vector cap, under which every item runs (`simd::capped`).
    cap: simd::Level,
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
            if let Err(e) = simd::capped(self.cap, || f(i, item)) {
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
    fn items_of_uneven_cost_spread_over_the_threads_under_the_callers_cap() {
        // Two threads, items that sleep; the first waits (boundedly) until another item has
        // started, so however late a loaded machine runs the helper, both threads take some.
        let started = AtomicUsize::new(0);
        // Each item also notes its vector level: under a cap on the forking thread, the
        // helper's items must run capped too.
        let mut items: Vec<Option<(std::thread::ThreadId, simd::Level)>> = vec![None; 8];
        let cap = simd::Level::Scalar;
        pool(2)
            .install(|| {
                simd::capped(cap, || {
                    spread(&mut items, true, |i, who| {
                        started.fetch_add(1, Ordering::SeqCst);
                        let t0 = Instant::now();
                        while i == 0 && started.load(Ordering::SeqCst) < 2 {
                            assert!(t0.elapsed() < Duration::from_secs(30), "no helper came");
                            std::thread::sleep(Duration::from_millis(1));
                        }
                        std::thread::sleep(Duration::from_millis(if i % 3 == 0 { 30 } else { 10 }));
                        *who = Some((std::thread::current().id(), simd::level()));
                        Ok(())
                    })
                })
            })
            .expect("no item failed");
        assert!(
            items.iter().flatten().all(|&(_, l)| l == cap),
            "an item ran above the forking thread's cap: {items:?}"
        );
        let mut threads: Vec<_> = items.iter().flatten().map(|&(t, _)| t).collect();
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
