//! What a training run shows in TensorBoard: the tags, written into the run's event file as
//! the recorder sees episodes and step reports, with the environment step as the step axis.
//!
//! Tags: `episode/return`, `episode/return_ma`, `episode/length`, `episode/distance_m`,
//! `return/<world>` (each world's episodes, the meta phase's per-world curves); every
//! `LOG_EVERY` steps `train/loss`, `train/aux_loss`, `train/td_abs`, `train/epsilon`,
//! `train/lr`, `replay/fill`, `perf/env_steps_per_s`, `perf/train_steps_per_s` and
//! `crashes/<kind>` (episodes the window's crashes of each kind ended); `probe/msf_m` and
//! `confirm/msf_m`; and `camera/q_values` (the frame with its Q-values) every
//! `log.image_every` episodes.

use std::time::Instant;

use anyhow::Result;

use crate::env::{Crash, Environment};
use crate::picture::{action_grid, frame_and_q, png};
use crate::rl::{EpisodeRecord, StepReport, Trainer};
use crate::sim::Collision;
use crate::tfevents::{EventFile, Value};

/// The tag of a crash kind.
fn crash_tag(c: Option<Crash>) -> &'static str {
    match c {
        Some(Crash::TooClose) => "crashes/too_close",
        Some(Crash::Collision(Collision::Contact)) => "crashes/contact",
        Some(Crash::Collision(Collision::OutOfBounds)) => "crashes/out_of_bounds",
        Some(Crash::Collision(Collision::Stuck)) => "crashes/stuck",
        None => "crashes/other",
    }
}

const CRASH_TAGS: [&str; 5] = [
    "crashes/too_close",
    "crashes/contact",
    "crashes/out_of_bounds",
    "crashes/stuck",
    "crashes/other",
];

/// A run's event file and what its window of steps has counted.
pub struct Board {
    pub events: EventFile,
    pub image_every: u64,
    pub grid: usize,
    crashes: [u64; 5],
    trained: u64,
    since: (Instant, u64),
}

impl Board {
    pub fn new(events: EventFile, image_every: u64, grid: usize, at: u64) -> Board {
        Board {
            events,
            image_every,
            grid,
            crashes: [0; 5],
            trained: 0,
            since: (Instant::now(), at),
        }
    }

    /// One ended episode: its curves, and the camera every `image_every` episodes.
    pub fn episode(
        &mut self,
        e: &EpisodeRecord,
        world: &str,
        return_ma: Option<f32>,
    ) -> Result<()> {
        let s = e.step;
        let ev = &mut self.events;
        ev.add(s, "episode/return", Value::Scalar(e.ret))?;
        if let Some(ma) = return_ma {
            ev.add(s, "episode/return_ma", Value::Scalar(ma))?;
        }
        ev.add(s, "episode/length", Value::Scalar(e.steps as f32))?;
        ev.add(s, "episode/distance_m", Value::Scalar(e.distance_m))?;
        ev.add(s, &format!("return/{world}"), Value::Scalar(e.ret))?;
        let k = CRASH_TAGS
            .iter()
            .position(|t| *t == crash_tag(e.crash))
            .unwrap_or(4);
        self.crashes[k] += 1;
        Ok(())
    }

    /// Drone 0's frame and its Q-values, when episode `episode` is due for one.
    pub fn camera<E: Environment + ?Sized>(
        &mut self,
        t: &Trainer,
        env: &E,
        episode: u64,
    ) -> Result<()> {
        if self.image_every == 0 || !episode.is_multiple_of(self.image_every) {
            return Ok(());
        }
        let (w, h) = env.frame_size();
        let q = t.q_values(0);
        let img = frame_and_q(
            env.observation(0).to_vec(),
            (w, h),
            q,
            action_grid(q.len(), self.grid),
            h.max(96),
        )?;
        let png = png(&img)?;
        self.events.add(
            t.step,
            "camera/q_values",
            Value::Png {
                width: img.width(),
                height: img.height(),
                png: &png,
            },
        )
    }

    /// A step's report: counted into the window.
    pub fn report(&mut self, r: &StepReport) {
        self.trained += u64::from(r.loss.is_some());
    }

    /// The window's figures at `step`, then a new window.
    pub fn window(
        &mut self,
        t: &Trainer,
        r: &StepReport,
        lr: f64,
        loss: Option<f32>,
    ) -> Result<()> {
        let step = t.step;
        let (at, from) = self.since;
        let secs = at.elapsed().as_secs_f32().max(1e-6);
        let ev = &mut self.events;
        if let Some(l) = loss {
            ev.add(step, "train/loss", Value::Scalar(l))?;
        }
        if let Some(a) = r.aux_loss {
            ev.add(step, "train/aux_loss", Value::Scalar(a))?;
        }
        if let Some(td) = r.td_abs {
            ev.add(step, "train/td_abs", Value::Scalar(td))?;
        }
        ev.add(step, "train/epsilon", Value::Scalar(1.0 - r.greedy))?;
        ev.add(step, "train/lr", Value::Scalar(lr as f32))?;
        let fill = t.replay.len() as f32 / t.replay.capacity().max(1) as f32;
        ev.add(step, "replay/fill", Value::Scalar(fill))?;
        let steps = (step - from) as f32 / secs;
        ev.add(step, "perf/env_steps_per_s", Value::Scalar(steps))?;
        let trained = self.trained as f32 / secs;
        ev.add(step, "perf/train_steps_per_s", Value::Scalar(trained))?;
        for (tag, n) in CRASH_TAGS.iter().zip(self.crashes) {
            ev.add(step, tag, Value::Scalar(n as f32))?;
        }
        self.crashes = [0; 5];
        self.trained = 0;
        self.since = (Instant::now(), step);
        Ok(())
    }
}
