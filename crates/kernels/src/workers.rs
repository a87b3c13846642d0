//! The kernels' own threads and their fork-join: a job's items are taken one at a time by
//! the thread that posted it and by up to a given number of workers, and a worker with
//! nothing to do spins for the next job (`parallel::spin_limit`), then polls for it while
//! yielding its core ([`STAY_AWAKE`] in all), before it sleeps.
//!
//! rayon's workers fall asleep soon after their last job, so the next fork-join paid a
//! wake-up (an interrupt to the core, dearer still on a virtual machine) that outlasts most of
//! a 64-px frame's ops: on two threads the frame ran no faster than on one. A worker awake
//! between the ops of a frame and between frames sees a new job as soon as it is posted.

// A job's function is shared with the workers with its lifetime erased: `fork` outlives every call.
#![allow(unsafe_code)]

use std::any::Any;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::Thread;
use std::time::{Duration, Instant};

use crate::parallel::{cores, spin_until};
use crate::simd::{capped, thread_cap, Level};

/// An item's function with its borrow's lifetime taken off: [`fork`] returns only once every
/// item that ran it has ended, and a worker calls it only for an item it took, before that.
type Erased = *const (dyn Fn(usize) + Sync + 'static);

struct Job {
    run: Erased,
    len: usize,
    /// The next untaken item.
    next: AtomicUsize,
    /// Workers that may still join.
    seats: AtomicUsize,
    /// Items not yet ended.
    left: AtomicUsize,
    poster: Thread,
    /// The poster's vector cap, under which every item runs (`simd::capped`).
    cap: Level,
    panic: Mutex<Option<Box<dyn Any + Send>>>,
}

// SAFETY: `run` points at a `Sync` function that outlives every call made through it (see
// `Erased`); the rest is atomics, a mutex and a thread handle.
unsafe impl Send for Job {}
unsafe impl Sync for Job {}

impl Job {
    fn run_item(&self, i: usize) {
        // SAFETY: i was taken by this thread alone and is below `len`, so `fork` is still
        // waiting for it and the function is alive.
        let run = unsafe { &*self.run };
        if let Err(p) = catch_unwind(AssertUnwindSafe(|| capped(self.cap, || run(i)))) {
            lock(&self.panic).get_or_insert(p);
        }
        if self.left.fetch_sub(1, Ordering::AcqRel) == 1 {
            self.poster.unpark();
        }
    }

    /// Runs untaken items until none is left.
    fn work(&self) {
        loop {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            if i >= self.len {
                return;
            }
            self.run_item(i);
        }
    }
}

struct Shared {
    /// Jobs with items that workers may take, newest last.
    jobs: Mutex<Vec<Arc<Job>>>,
    /// Jobs posted so far: an idle worker watches it change.
    posted: AtomicUsize,
    /// Workers not asleep.
    awake: AtomicUsize,
    asleep: Mutex<()>,
    wake: Condvar,
    /// Workers started so far.
    started: Mutex<usize>,
}

static SHARED: Shared = Shared {
    jobs: Mutex::new(Vec::new()),
    posted: AtomicUsize::new(0),
    awake: AtomicUsize::new(0),
    asleep: Mutex::new(()),
    wake: Condvar::new(),
    started: Mutex::new(0),
};

/// A poisoned lock's data is still whole here: every section under these locks is a push, a
/// removal or a counter.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Whether a worker is awake now (spinning for a job or running one), so a fork would not
/// wait for a wake-up.
pub fn workers_awake() -> bool {
    SHARED.awake.load(Ordering::Relaxed) > 0
}

/// Starts workers until there are `n`; false if none could be started.
fn ensure_workers(n: usize) -> bool {
    let mut started = lock(&SHARED.started);
    while *started < n {
        let i = *started;
        let spawned = std::thread::Builder::new()
            .name(format!("navrl-kernel-{i}"))
            .spawn(worker);
        if let Err(e) = spawned {
            tracing::warn!("kernel thread {i} did not start ({e}); running on fewer cores");
            break;
        }
        SHARED.awake.fetch_add(1, Ordering::Relaxed);
        *started += 1;
    }
    *started > 0
}

fn worker() {
    let s = &SHARED;
    loop {
        // Read before the scan: a job posted after it changes the count, one before is found.
        let seen = s.posted.load(Ordering::SeqCst);
        if let Some(job) = take_seat() {
            job.work();
            continue;
        }
        if spin_until(|| s.posted.load(Ordering::Acquire) != seen) || stay_awake(seen) {
            continue;
        }
        let mut guard = lock(&s.asleep);
        s.awake.fetch_sub(1, Ordering::SeqCst);
        while s.posted.load(Ordering::SeqCst) == seen {
            guard = s.wake.wait(guard).unwrap_or_else(|e| e.into_inner());
        }
        s.awake.fetch_add(1, Ordering::SeqCst);
    }
}

/// How long an idle worker stays awake in all. A 64-px frame's stretches between forks on
/// the caller alone (standardising the frame, the epilogues, the dueling sum) outlast the
/// caller's own spin, and a worker asleep at the next fork leaves that op on one core.
const STAY_AWAKE: Duration = Duration::from_millis(1);

/// Past the first spin: polls for a job posted after `seen` until [`STAY_AWAKE`], yielding
/// the core between polls to any other thread that wants it (the simulator's); whether one
/// came. Not on one core, where the poll would only keep the poster from running.
fn stay_awake(seen: usize) -> bool {
    if cores() < 2 {
        return false;
    }
    let start = Instant::now();
    while start.elapsed() < STAY_AWAKE {
        if SHARED.posted.load(Ordering::Acquire) != seen {
            return true;
        }
        std::thread::yield_now();
    }
    false
}

/// A seat in the newest job that has items left and room for a worker.
fn take_seat() -> Option<Arc<Job>> {
    let jobs = lock(&SHARED.jobs);
    jobs.iter()
        .rev()
        .find(|j| {
            j.next.load(Ordering::Relaxed) < j.len
                && j.seats
                    .fetch_update(Ordering::AcqRel, Ordering::Relaxed, |s| s.checked_sub(1))
                    .is_ok()
        })
        .cloned()
}

/// Runs `f(i)` for every i below `len`, on the calling thread and up to `helpers` workers,
/// the caller taking item 0 first; returns once all have ended. A panic in an item is raised
/// here then.
pub fn fork(len: usize, helpers: usize, f: &(dyn Fn(usize) + Sync)) {
    let helpers = helpers.min(len.saturating_sub(1));
    if helpers == 0 || !ensure_workers(helpers) {
        return (0..len).for_each(f);
    }
    let run: *const (dyn Fn(usize) + Sync + '_) = f;
    // SAFETY: only the lifetime changes; see `Erased`.
    let run: Erased = unsafe { std::mem::transmute(run) };
    let job = Arc::new(Job {
        run,
        len,
        next: AtomicUsize::new(1),
        seats: AtomicUsize::new(helpers),
        left: AtomicUsize::new(len),
        poster: std::thread::current(),
        cap: thread_cap(),
        panic: Mutex::new(None),
    });
    let s = &SHARED;
    lock(&s.jobs).push(job.clone());
    s.posted.fetch_add(1, Ordering::SeqCst);
    if s.awake.load(Ordering::SeqCst) < helpers {
        let _guard = lock(&s.asleep);
        s.wake.notify_all();
    }
    job.run_item(0);
    job.work();
    lock(&s.jobs).retain(|j| !Arc::ptr_eq(j, &job));
    // The workers' last items started before the caller found none left.
    if !spin_until(|| job.left.load(Ordering::Acquire) == 0) {
        while job.left.load(Ordering::Acquire) != 0 {
            std::thread::park();
        }
    }
    let panic = lock(&job.panic).take();
    if let Some(p) = panic {
        resume_unwind(p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_runs_once_nested_forks_too() {
        for (len, helpers) in [(1, 3), (2, 1), (7, 2), (40, 3)] {
            let runs: Vec<AtomicUsize> = (0..len).map(|_| AtomicUsize::new(0)).collect();
            let inner = AtomicUsize::new(0);
            fork(len, helpers, &|i| {
                runs[i].fetch_add(1, Ordering::Relaxed);
                // A fork from inside an item, on a worker or the caller.
                fork(3, 1, &|_| {
                    inner.fetch_add(1, Ordering::Relaxed);
                });
            });
            assert!(
                runs.iter().all(|r| r.load(Ordering::Relaxed) == 1),
                "{len} items over {helpers} workers: {runs:?}"
            );
            assert_eq!(inner.load(Ordering::Relaxed), 3 * len);
        }
    }

    #[test]
    fn every_item_runs_under_the_posters_vector_cap() {
        let full = crate::simd::level();
        for cap in Level::ALL {
            let poster = std::thread::current().id();
            let on_worker = AtomicUsize::new(0);
            let levels: Vec<Mutex<Option<Level>>> = (0..8).map(|_| Mutex::new(None)).collect();
            capped(cap, || {
                fork(8, 2, &|i| {
                    *lock(&levels[i]) = Some(crate::simd::level());
                    if std::thread::current().id() != poster {
                        on_worker.fetch_add(1, Ordering::Relaxed);
                    } else if i == 0 {
                        // Item 0 is the poster's: it waits (bounded) until a worker has taken an
                        // item, so the test cannot pass with every item on the poster.
                        let start = Instant::now();
                        while on_worker.load(Ordering::Relaxed) == 0
                            && start.elapsed() < Duration::from_secs(30)
                        {
                            std::thread::sleep(Duration::from_millis(1));
                        }
                    }
                })
            });
            assert!(
                on_worker.load(Ordering::Relaxed) > 0,
                "no item ran on a worker"
            );
            for (i, l) in levels.iter().enumerate() {
                assert_eq!(*lock(l), Some(cap.min(full)), "item {i} under {cap:?}");
            }
        }
    }

    #[test]
    fn a_panic_on_a_worker_reaches_the_poster_after_every_item() {
        let ended = AtomicUsize::new(0);
        let out = catch_unwind(AssertUnwindSafe(|| {
            fork(6, 2, &|i| {
                std::thread::sleep(std::time::Duration::from_millis(2));
                ended.fetch_add(1, Ordering::Relaxed);
                assert_ne!(i, 4, "item {i} panics");
            })
        }));
        assert!(out.is_err());
        assert_eq!(
            ended.load(Ordering::Relaxed),
            6,
            "fork returned before an item ended"
        );
    }
}
