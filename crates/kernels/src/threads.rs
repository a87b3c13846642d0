//! How many cores the kernels may use, the fan-out over them, and per-thread scratch.
//!
//! A process-wide setting rather than an argument: the kernels are reached through burn's
//! backend dispatch, which carries tensors, not configuration.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::workers::{fork, workers_awake};
use crate::parallel::cores;

static THREADS: AtomicUsize = AtomicUsize::new(0);

/// Caps the threads of the kernels (`0` = every core). Results do not depend on it: the work
/// is cut by shape, not by thread count.
pub fn set_threads(n: usize) {
    THREADS.store(n, Ordering::Relaxed);
}

/// The threads the kernels use now: this thread's own count if [`with_threads`] set one,
/// else the process's.
pub fn threads() -> usize {
    match OWN_THREADS.get() {
        0 => match THREADS.load(Ordering::Relaxed) {
            0 => cores(),
            n => n,
        },
        n => n,
    }
}

thread_local! {
    static INLINE: Cell<bool> = const { Cell::new(false) };
    static OWN_THREADS: Cell<usize> = const { Cell::new(0) };
}

/// Runs `f` with the ops this thread calls split over `n` threads, whatever [`set_threads`]
/// says meanwhile on other threads: a test comparing thread counts keeps its own while other
/// tests in the process load configs that set the process's count. The calling thread
/// decides an op's split; a fork nested inside a worker's item takes the process's count.
pub fn with_threads<R>(n: usize, f: impl FnOnce() -> R) -> R {
    crate::local::with_local(&OWN_THREADS, n, f)
}

/// Runs `f` with the kernels on the calling thread only: for a caller that already spreads
/// coarser work over the cores (a share of a batch per thread), where a fork-join per op
/// would only add wake-ups.
pub fn inline<R>(f: impl FnOnce() -> R) -> R {
    crate::local::with_local(&INLINE, true, f)
}

/// Work (multiply-adds, or element operations) below which a fork-join costs more than it
/// saves when the workers are asleep: waking one is an interrupt to its core.
const PARALLEL_WORK: usize = 1 << 21;

/// The same while a worker is awake (spinning for the next job), when a fork costs a few
/// atomic operations and no interrupt.
const PARALLEL_WORK_AWAKE: usize = 1 << 17;

/// Runs `f` on every item, over up to [`threads`] threads when the items' total `work` is
/// worth it: the caller and `t - 1` of the kernels' workers each take the next untaken item,
/// and the caller spins for the last ones, so no more threads run than there are cores.
pub fn for_each<I: Send>(items: Vec<I>, work: usize, f: impl Fn(I) + Sync + Send) {
    let worth = if workers_awake() {
        PARALLEL_WORK_AWAKE
    } else {
        PARALLEL_WORK
    };
    let t = if INLINE.get() || work < worth {
        1
    } else {
        threads().min(items.len())
    };
    if t < 2 {
        return items.into_iter().for_each(f);
    }
    fork_items(items, t - 1, |_, item| f(item));
}

/// `f(i, item)` of every item, over the caller and up to `helpers` of the kernels' workers
/// (`workers::fork`, which hands each index to one thread), the caller taking item 0.
fn fork_items<I: Send>(items: Vec<I>, helpers: usize, f: impl Fn(usize, I) + Sync) {
    let slots: Vec<Mutex<Option<I>>> = items.into_iter().map(|i| Mutex::new(Some(i))).collect();
    fork(slots.len(), helpers, &|i| {
        let item = slots[i].lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(item) = item {
            f(i, item)
        }
    });
}

/// `f` of every item, in item order: one item per thread with the kernels inline when the
/// threads are no more than the items, else the kernels spread each item over the cores.
/// The caller runs the first item and the kernels' workers the others, whose threads live as
/// long as the process (and so keep their scratch and allocator caches between calls); the
/// caller then spins for the others before it sleeps. Inside [`inline`], one item after the
/// other on the calling thread. A panic in an item is raised here once all have ended.
pub fn in_parallel<I: Send, R: Send>(items: Vec<I>, f: impl Fn(I) -> R + Sync) -> Vec<R> {
    let threads = threads();
    if threads < 2 || items.len() < 2 || INLINE.get() {
        return items.into_iter().map(f).collect();
    }
    let one_each = threads <= items.len();
    let out: Vec<Mutex<Option<R>>> = items.iter().map(|_| Mutex::new(None)).collect();
    fork_items(items, threads - 1, |i, item| {
        let r = if one_each {
            inline(|| f(item))
        } else {
            f(item)
        };
        *out[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
    });
    out.into_iter()
        .map(|r| {
            r.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .expect("every item ran: a panic would have been raised by the fork")
        })
        .collect()
}

thread_local! {
    /// Sets of buffers, one taken per call in flight on the thread: a kernel that runs
    /// inside another's scratch (a Winograd layer inside the chain) takes a set of its own.
    static SCRATCH: RefCell<Vec<Vec<Vec<f32>>>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` with `N` scratch buffers of the given lengths, kept per thread between calls
/// (nested calls each get their own). Their contents are stale: every user overwrites what
/// it reads.
pub fn with_scratch<const N: usize, R>(
    lens: [usize; N],
    f: impl FnOnce([&mut [f32]; N]) -> R,
) -> R {
    let mut bufs = SCRATCH.with(|s| s.borrow_mut().pop()).unwrap_or_default();
    bufs.resize_with(bufs.len().max(N), Vec::new);
    for (b, &len) in bufs.iter_mut().zip(&lens) {
        if b.len() < len {
            b.resize(len, 0.0);
        }
    }
    let out = {
        let mut it = bufs.iter_mut();
        let views: [&mut [f32]; N] =
            std::array::from_fn(|i| &mut it.next().expect("N buffers")[..lens[i]]);
        f(views)
    };
    SCRATCH.with(|s| s.borrow_mut().push(bufs));
    out
}

/// Most images in a chunk, so a batch of 32 still splits across cores.
const MAX_CHUNK: usize = 8;

/// A batch cut into `(first image, images)` chunks of about `target_bytes` of scratch each
/// (`bytes_per_image` apiece), at most [`MAX_CHUNK`] images: a function of the shape alone.
pub fn batch_chunks(
    batch: usize,
    bytes_per_image: usize,
    target_bytes: usize,
) -> Vec<(usize, usize)> {
    let c = (target_bytes / bytes_per_image.max(1)).clamp(1, MAX_CHUNK.min(batch.max(1)));
    (0..batch)
        .step_by(c)
        .map(|b| (b, c.min(batch - b)))
        .collect()
}

/// Pairs each chunk with its own part of `buf` (`per_image` elements an image), so threads
/// write disjoint slices.
pub fn per_chunk<'a, T>(
    buf: &'a mut [T],
    chunks: &[(usize, usize)],
    per_image: usize,
) -> Vec<((usize, usize), &'a mut [T])> {
    let mut rest = buf;
    let mut out = Vec::with_capacity(chunks.len());
    for &(b0, images) in chunks {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(images * per_image);
        out.push(((b0, images), head));
        rest = tail;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shares of a batch run on the caller and the kernels' pool, never on a thread
    /// started for the call, in item order, with the kernels inline when each has a thread.
    #[test]
    fn shares_run_on_the_caller_and_the_pool_in_item_order() {
        if threads() < 2 {
            return;
        }
        let me = std::thread::current().id();
        for n in [2, 5] {
            let out = in_parallel((0..n).collect(), |i: usize| {
                let t = std::thread::current();
                let known =
                    t.id() == me || t.name().is_some_and(|n| n.starts_with("navrl-kernel-"));
                (i, known, INLINE.get())
            });
            assert_eq!(
                out.iter().map(|r| r.0).collect::<Vec<_>>(),
                (0..n).collect::<Vec<_>>()
            );
            assert!(
                out.iter().all(|r| r.1),
                "{n} items: a share ran on a fresh thread"
            );
            assert!(
                out.iter().all(|r| r.2 == (threads() <= n)),
                "{n} items: {out:?}"
            );
        }
    }

    #[test]
    fn a_panic_in_a_share_reaches_the_caller() {
        let out = std::panic::catch_unwind(|| {
            in_parallel(vec![0, 1, 2], |i: usize| {
                assert_ne!(i, 2, "share {i} panics")
            })
        });
        assert!(out.is_err());
    }
}
