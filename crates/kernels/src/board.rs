//! Items of work that any thread may take: the thread that owns them and whoever would
//! otherwise sit waiting for their result.
//!
//! Items handed to a pool wait, queued, for a pool thread, while the thread that will wait
//! for their results may be idle. A board needs no thread of its own: the acting thread, once
//! it has flown its steps and comes to wait for the training step, takes a share itself.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};

use super::threads::inline;
use crate::parallel::spin_until;
use crate::simd::{capped, thread_cap, Level};

type Item<R> = Box<dyn FnOnce() -> R + Send>;

struct State<R> {
    /// Items not yet taken, the first last (taken by `pop`).
    todo: Vec<(usize, Item<R>)>,
    results: Vec<Option<std::thread::Result<R>>>,
    /// Items taken and not yet finished.
    running: usize,
}

pub struct Board<R> {
    state: Mutex<State<R>>,
    finished: Condvar,
    /// Items not yet finished, read without the lock by a thread spinning in `finish`.
    unfinished: AtomicUsize,
    /// The vector cap of the thread that made the board, under which every item runs.
    cap: Level,
}

impl<R: Send> Board<R> {
    pub fn new(items: Vec<Item<R>>) -> Self {
        let n = items.len();
        let todo = items.into_iter().enumerate().rev().collect();
        Board {
            state: Mutex::new(State {
                todo,
                results: (0..n).map(|_| None).collect(),
                running: 0,
            }),
            finished: Condvar::new(),
            unfinished: AtomicUsize::new(n),
            cap: thread_cap(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State<R>> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Runs items, the kernels inline, until none is left to take; returns how many it ran.
    /// Never waits for items other threads are running, and never panics for an item: a
    /// panic is kept for [`finish`](Self::finish) to raise.
    pub fn help(&self) -> usize {
        let mut ran = 0;
        loop {
            let (i, item) = {
                let mut s = self.lock();
                let Some(next) = s.todo.pop() else {
                    return ran;
                };
                s.running += 1;
                next
            };
            let r = catch_unwind(AssertUnwindSafe(|| capped(self.cap, || inline(item))));
            let mut s = self.lock();
            s.results[i] = Some(r);
            s.running -= 1;
            self.unfinished.fetch_sub(1, Ordering::Release);
            drop(s);
            self.finished.notify_all();
            ran += 1;
        }
    }

    /// Helps, then waits for the items others took (spinning a little before it sleeps, as
    /// the other thread is mid-item); every result, in item order. Raises an item's panic
    /// here.
    pub fn finish(&self) -> Vec<R> {
        self.help();
        spin_until(|| self.unfinished.load(Ordering::Acquire) == 0);
        let mut s = self.lock();
        while s.running > 0 {
            s = self.finished.wait(s).unwrap_or_else(|e| e.into_inner());
        }
        std::mem::take(&mut s.results)
            .into_iter()
            .map(
                |r| match r.expect("every item ran: none left to take, none running") {
                    Ok(v) => v,
                    Err(panic) => resume_unwind(panic),
                },
            )
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;

    fn items(n: usize, ms: u64) -> Vec<Item<(usize, std::thread::ThreadId)>> {
        (0..n)
            .map(|i| {
                Box::new(move || {
                    std::thread::sleep(std::time::Duration::from_millis(ms));
                    (i, std::thread::current().id())
                }) as Item<_>
            })
            .collect()
    }

    #[test]
    fn results_come_in_item_order_whoever_ran_them() {
        let board = Arc::new(Board::new(items(6, 20)));
        let helper = {
            let b = board.clone();
            std::thread::spawn(move || b.help())
        };
        let out = board.finish();
        let helped = helper.join().expect("the helper ran");
        assert_eq!(
            out.iter().map(|r| r.0).collect::<Vec<_>>(),
            (0..6).collect::<Vec<_>>()
        );
        let me = std::thread::current().id();
        let here = out.iter().filter(|r| r.1 == me).count();
        assert_eq!(here + helped, 6, "each item ran once");
    }

    #[test]
    fn a_helper_after_the_end_finds_nothing_and_does_not_wait() {
        let board = Board::new(items(2, 0));
        assert_eq!(board.finish().len(), 2);
        assert_eq!(board.help(), 0);
    }

    #[test]
    fn a_panic_in_a_helper_is_raised_by_finish_not_in_the_helper() {
        let board: Arc<Board<u8>> = Arc::new(Board::new(vec![Box::new(|| panic!("share"))]));
        let b = board.clone();
        let helped = std::thread::spawn(move || b.help()).join();
        assert_eq!(helped.ok(), Some(1), "the helper survived its item's panic");
        let raised = catch_unwind(AssertUnwindSafe(|| board.finish()));
        assert!(raised.is_err(), "finish raised it");
    }
}
