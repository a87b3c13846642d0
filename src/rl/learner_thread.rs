//! The thread a background training step runs on: one for the learner's life, not one per
//! step. A thread of its own per step paid for its start and, worse, for every per-thread
//! buffer the kernels and the allocator keep (gemm's and navrl's scratch, malloc's arena),
//! which a fresh thread builds again: with lastK's small cached steps that cost more than the
//! overlap won.
//!
//! Each side waits for the other by spinning a little before it sleeps
//! ([`spin_until`]): a wake-up comes twice a step, and beside a cached lastK step, which is
//! short, it would keep both threads waiting a good part of a fine-tune.

use std::sync::mpsc::{channel, Receiver, RecvError, Sender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::{anyhow, Result};

use super::replay::Batch;
use super::step::{ShareBoard, StepContext, TrainStats, Trainable};
use crate::parallel::spin_until;
use navrl_kernels::simd::{capped, thread_cap, Level};

/// A step to run: its context, state and batch, and its shares' board when it has one.
pub type Job = (StepContext, Box<Trainable>, Batch, Option<Arc<ShareBoard>>);
pub type Done = (Box<Trainable>, Batch, Result<TrainStats>);

pub struct LearnerThread {
    /// Each step with the vector cap of the thread that handed it over, which it runs under.
    jobs: Option<Sender<(Job, Level)>>,
    done: Receiver<Done>,
    handle: Option<JoinHandle<()>>,
}

impl LearnerThread {
    pub fn spawn() -> Result<Self> {
        let (jobs, inbox) = channel::<(Job, Level)>();
        let (outbox, done) = channel();
        let handle = std::thread::Builder::new()
            .name("navrl-learner".into())
            .spawn(move || {
                // Ends when the learner drops its sender.
                while let Ok(((ctx, mut t, batch, board), cap)) = recv_soon(&inbox) {
                    // As the step would run inline, on the thread that handed it over.
                    let stats = capped(cap, || ctx.train_on(&mut t, &batch, board.as_deref()));
                    if outbox.send((t, batch, stats)).is_err() {
                        return;
                    }
                }
            })
            .map_err(|e| anyhow!("starting the training thread: {e}"))?;
        Ok(LearnerThread {
            jobs: Some(jobs),
            done,
            handle: Some(handle),
        })
    }

    /// Hands a step to the thread.
    pub fn start(&self, job: Job) -> Result<()> {
        self.jobs
            .as_ref()
            .and_then(|j| j.send((job, thread_cap())).ok())
            .ok_or_else(|| anyhow!("the training thread has stopped"))
    }

    /// Waits for the step handed over last.
    pub fn finish(&self) -> Result<Done> {
        recv_soon(&self.done).map_err(|_| anyhow!("the training thread panicked"))
    }
}

/// `rx.recv()`, spinning a little first (`parallel::spin_until`).
fn recv_soon<T>(rx: &Receiver<T>) -> Result<T, RecvError> {
    let mut got = None;
    spin_until(|| {
        got = match rx.try_recv() {
            Ok(v) => Some(Ok(v)),
            Err(TryRecvError::Disconnected) => Some(Err(RecvError)),
            Err(TryRecvError::Empty) => None,
        };
        got.is_some()
    });
    got.unwrap_or_else(|| rx.recv())
}

impl Drop for LearnerThread {
    fn drop(&mut self) {
        drop(self.jobs.take());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
