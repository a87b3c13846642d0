//! The thread a background training step runs on: one for the learner's life, not one per
//! step. A thread of its own per step paid for its start and, worse, for every per-thread
//! buffer the kernels and the allocator keep (gemm's and navrl's scratch, malloc's arena),
//! which a fresh thread builds again: with lastK's small cached steps that cost more than the
//! overlap won.

use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::{anyhow, Result};

use super::replay::Batch;
use super::step::{ShareBoard, StepContext, TrainStats, Trainable};

/// A step to run: its context, state and batch, and its shares' board when it has one.
pub type Job = (StepContext, Box<Trainable>, Batch, Option<Arc<ShareBoard>>);
pub type Done = (Box<Trainable>, Batch, Result<TrainStats>);

pub struct LearnerThread {
    jobs: Option<Sender<Job>>,
    done: Receiver<Done>,
    handle: Option<JoinHandle<()>>,
}

impl LearnerThread {
    pub fn spawn() -> Result<Self> {
        let (jobs, inbox) = channel::<Job>();
        let (outbox, done) = channel();
        let handle = std::thread::Builder::new()
            .name("navrl-learner".into())
            .spawn(move || {
                // Ends when the learner drops its sender.
                while let Ok((ctx, mut t, batch, board)) = inbox.recv() {
                    let stats = ctx.train_on(&mut t, &batch, board.as_deref());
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
            .and_then(|j| j.send(job).ok())
            .ok_or_else(|| anyhow!("the training thread has stopped"))
    }

    /// Waits for the step handed over last.
    pub fn finish(&self) -> Result<Done> {
        self.done
            .recv()
            .map_err(|_| anyhow!("the training thread panicked"))
    }
}

impl Drop for LearnerThread {
    fn drop(&mut self) {
        drop(self.jobs.take());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
