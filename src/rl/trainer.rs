//! The training loop of Algorithm 1 over any [`Environment`]: act epsilon-greedily, step,
//! store (s, a, r, s'), train every `train_every` steps on a PER batch, copy the target every
//! `target_every` steps. The same loop serves the simulator, a vectorised simulator and a
//! real drone; the caller owns the environment and may switch its world between calls.

use anyhow::{bail, Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::ddqn::{Learner, TrainStats};
use super::replay::{Batch, FrameId, Replay, ReplayConfig, Transition};
use super::schedule::argmax;
use super::schedule::{greedy_probability, per_beta};
use crate::env::{Crash, Environment};
use crate::rl::RlConfig;

/// One finished episode (crash to crash).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRecord {
    pub episode: u64,
    /// Environment step at which it ended.
    pub step: u64,
    /// Undiscounted sum of rewards.
    pub ret: f32,
    /// Safe flight: horizontal distance before the crash.
    pub distance_m: f32,
    pub steps: u32,
    pub drone: usize,
    /// Which world (context) it flew in.
    pub context: usize,
    /// What ended it.
    pub crash: Option<Crash>,
}

/// What a call to [`Trainer::step`] did.
#[derive(Debug, Clone, Default)]
pub struct StepReport {
    /// The action each drone flew.
    pub actions: Vec<usize>,
    pub episodes: Vec<EpisodeRecord>,
    pub loss: Option<f32>,
    /// The auxiliary depth loss of that training step, when the learner has one.
    pub aux_loss: Option<f32>,
    /// The mean |TD error| over that training step's batch.
    pub td_abs: Option<f32>,
    pub greedy: f32,
}

#[derive(Debug, Clone, Copy, Default)]
struct Running {
    ret: f32,
    steps: u32,
}

pub struct Trainer {
    pub learner: Learner,
    pub replay: Replay,
    cfg: RlConfig,
    rng: StdRng,
    /// Environment steps taken (one per call to `step`, whatever the number of drones).
    pub step: u64,
    pub episodes: u64,
    current: Vec<FrameId>,
    current_q: Vec<f32>,
    /// Running episode statistics per context (world) and drone.
    running: Vec<Vec<Running>>,
    context: usize,
    batch: Batch,
    /// A background step's report not yet handed out (settled at a target sync).
    unreported: Option<TrainStats>,
    /// Learning is off (pure evaluation) when false.
    pub learn: bool,
}

impl Trainer {
    pub fn new(learner: Learner, cfg: &RlConfig, env: &dyn Environment, seed: u64) -> Result<Self> {
        let (w, h) = env.frame_size();
        let [sh, sw] = learner.spec().input;
        if (w as usize, h as usize) != (sw, sh) {
            bail!("the environment renders {w}x{h} frames but the network takes {sw}x{sh}");
        }
        if env.num_actions() != learner.spec().actions {
            bail!(
                "the environment has {} actions but the network {}",
                env.num_actions(),
                learner.spec().actions
            );
        }
        let replay = Replay::new(ReplayConfig {
            capacity: cfg.buffer,
            frame_bytes: (3 * w * h) as usize,
            feature_dim: learner.feature_dim(),
            aux_dim: learner.aux_grid().map_or(0, |g| g * g),
            streams: env.num_envs(),
            alpha: cfg.per_alpha,
            eps: cfg.per_eps,
        });
        let per = replay.bytes_per_transition();
        tracing::info!(
            "replay: {} transitions x {per} bytes (frame, cached features, depth target, record) = {:.0} MB",
            cfg.buffer,
            (per * cfg.buffer) as f64 / 1e6
        );
        let mut t = Trainer {
            learner,
            replay,
            cfg: cfg.clone(),
            rng: StdRng::seed_from_u64(seed ^ 0xD1CE),
            step: 0,
            episodes: 0,
            current: vec![],
            current_q: vec![],
            running: vec![],
            context: 0,
            batch: Batch::default(),
            unreported: None,
            learn: true,
        };
        t.observe(env)?;
        Ok(t)
    }

    /// Stores the environment's current frames as the drones' states (after a world switch).
    pub fn set_context(&mut self, context: usize, env: &dyn Environment) -> Result<()> {
        self.context = context;
        self.observe(env)
    }

    fn observe(&mut self, env: &dyn Environment) -> Result<()> {
        let k = env.num_envs();
        let frames: Vec<&[u8]> = (0..k).map(|i| env.observation(i)).collect();
        let ev = self.learner.evaluate(&frames)?;
        let d = self.learner.feature_dim();
        let depth = self.depth_targets(env)?;
        self.current = (0..k)
            .map(|i| {
                self.replay.add_frame(
                    frames[i],
                    (d > 0).then(|| &ev.features[i * d..(i + 1) * d]),
                    depth.as_ref().map(|t| t[i].as_slice()),
                )
            })
            .collect();
        self.current_q = ev.q;
        while self.running.len() <= self.context {
            self.running.push(vec![Running::default(); k]);
        }
        Ok(())
    }

    /// The drones' current depth maps, when the learner trains an auxiliary depth loss.
    fn depth_targets(&self, env: &dyn Environment) -> Result<Option<Vec<Vec<f32>>>> {
        let Some(grid) = self.learner.aux_grid() else {
            return Ok(None);
        };
        (0..env.num_envs())
            .map(|i| {
                env.depth_grid(i, grid).with_context(|| {
                    "the auxiliary depth loss needs depth images, which this environment has not"
                })
            })
            .collect::<Result<Vec<_>>>()
            .map(Some)
    }

    pub fn greedy_probability(&self) -> f32 {
        let c = &self.cfg;
        greedy_probability(
            c.epsilon_schedule,
            self.step,
            (c.wait_before_train, c.epsilon_saturation),
            c.greedy_start,
            c.greedy_max,
        )
    }

    /// Q-values of drone `i`'s current frame.
    pub fn q_values(&self, i: usize) -> &[f32] {
        let a = self.learner.spec().actions;
        &self.current_q[i * a..(i + 1) * a]
    }

    /// One environment step of every drone, then learning as the schedule says.
    pub fn step(&mut self, env: &mut dyn Environment) -> Result<StepReport> {
        self.step_with(env, &[])
    }

    /// As [`Trainer::step`], but drone `i` flies `expert[i]` where that is given (an operator
    /// in control); expert transitions are pinned in the replay, never evicted.
    pub fn step_with(
        &mut self,
        env: &mut dyn Environment,
        expert: &[Option<usize>],
    ) -> Result<StepReport> {
        let k = env.num_envs();
        let a_n = self.learner.spec().actions;
        let greedy = if self.learn {
            self.greedy_probability()
        } else {
            1.0
        };
        let actions: Vec<usize> = (0..k)
            .map(|i| {
                if let Some(a) = expert.get(i).copied().flatten() {
                    a
                } else if self.rng.random::<f32>() < greedy {
                    argmax(self.q_values(i))
                } else {
                    self.rng.random_range(0..a_n)
                }
            })
            .collect();
        let pinned: Vec<bool> = (0..k)
            .map(|i| expert.get(i).copied().flatten().is_some())
            .collect();
        let mut report = self.store_step(env, &actions, &pinned, self.learn)?;
        report.greedy = greedy;
        if self.learn
            && self.step >= self.cfg.wait_before_train
            && self.replay.len() >= self.cfg.batch
        {
            if self.step.is_multiple_of(self.cfg.train_every) {
                let stats = if self.cfg.overlap {
                    self.train_behind()?
                } else {
                    Some(self.train_once()?)
                };
                if let Some(stats) = stats {
                    report.loss = Some(stats.loss);
                    report.aux_loss = stats.aux_loss;
                    let n = stats.td_abs.len().max(1) as f32;
                    report.td_abs = Some(stats.td_abs.iter().sum::<f32>() / n);
                }
            }
            if self.step.is_multiple_of(self.cfg.target_every) {
                self.settle()?;
                self.learner.sync_target()?;
            }
        }
        Ok(report)
    }

    /// A step whose actions were already flown (a recorded flight replayed through its
    /// environment): stored exactly as [`Trainer::step_with`] stores it (`pinned`: the
    /// operator's), with no training.
    pub fn step_recorded(
        &mut self,
        env: &mut dyn Environment,
        actions: &[usize],
        pinned: &[bool],
    ) -> Result<StepReport> {
        self.store_step(env, actions, pinned, true)
    }

    /// Steps `env` with `actions` and (when `store`) keeps the transitions.
    fn store_step(
        &mut self,
        env: &mut dyn Environment,
        actions: &[usize],
        pinned: &[bool],
        store: bool,
    ) -> Result<StepReport> {
        let k = env.num_envs();
        let steps = env.step(actions)?;
        let frames: Vec<&[u8]> = (0..k).map(|i| env.observation(i)).collect();
        let ev = self.learner.evaluate(&frames)?;
        let d = self.learner.feature_dim();
        let depth = self.depth_targets(env)?;
        let mut report = StepReport {
            actions: actions.to_vec(),
            ..Default::default()
        };
        for i in 0..k {
            let next = self.replay.add_frame(
                frames[i],
                (d > 0).then(|| &ev.features[i * d..(i + 1) * d]),
                depth.as_ref().map(|t| t[i].as_slice()),
            );
            let s = steps[i];
            if store {
                let t = Transition {
                    state: self.current[i],
                    action: actions[i] as u16,
                    reward: s.reward,
                    next: (!s.done).then_some(next),
                };
                if pinned.get(i).copied().unwrap_or(false) {
                    self.replay.push_pinned(t);
                } else {
                    self.replay.push(t);
                }
            }
            let run = &mut self.running[self.context][i];
            run.ret += s.reward;
            run.steps += 1;
            if s.done {
                self.episodes += 1;
                report.episodes.push(EpisodeRecord {
                    episode: self.episodes,
                    step: self.step + 1,
                    ret: run.ret,
                    distance_m: s.episode_m,
                    steps: run.steps,
                    drone: i,
                    context: self.context,
                    crash: s.crash,
                });
                *run = Running::default();
            }
            self.current[i] = next;
        }
        self.current_q = ev.q;
        self.step += 1;
        Ok(report)
    }

    /// One PER mini-batch update, here and now.
    pub fn train_once(&mut self) -> Result<TrainStats> {
        self.settle()?;
        self.sample_batch();
        let stats = self.learner.train_step(&self.batch)?;
        let b = &self.batch;
        self.replay
            .update_priorities(&b.slots, &b.stamps, &stats.td_abs);
        Ok(stats)
    }

    /// The overlapped update: finishes the step in flight (its weights take over, its
    /// priorities are written), starts the next on a batch sampled now and takes its share
    /// of that step before flying on. Returns the finished step's report.
    ///
    /// The share comes first and the flying after: the learner's thread then sums and
    /// applies the gradients while this thread flies, where a share taken at the next turn
    /// left the learner's thread waiting for it through the flying and this one waiting
    /// through the sum and apply. The flying uses the same weights either way (those
    /// settled here), so the run is the same.
    fn train_behind(&mut self) -> Result<Option<TrainStats>> {
        self.settle()?;
        let done = self.unreported.take();
        self.sample_batch();
        self.learner.start_train(std::mem::take(&mut self.batch))?;
        self.learner.help_train();
        Ok(done)
    }

    /// A PER batch into `self.batch`, with this step's importance-sampling exponent.
    fn sample_batch(&mut self) {
        let beta = per_beta(self.step, self.cfg.per_beta0, self.cfg.per_beta_steps);
        self.replay
            .sample(self.cfg.batch, beta, &mut self.rng, &mut self.batch);
    }

    /// Finishes a training step running in the background, if any: its weights take over
    /// and its priorities are written (its report goes out with the next turn's). Whoever
    /// reads or saves the weights as final calls this first.
    pub fn settle(&mut self) -> Result<()> {
        let Some((stats, batch)) = self.learner.finish_train()? else {
            return Ok(());
        };
        self.replay
            .update_priorities(&batch.slots, &batch.stamps, &stats.td_abs);
        self.batch = batch;
        self.unreported = Some(stats);
        Ok(())
    }
}
