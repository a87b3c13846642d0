//! The Double-DQN learner: online and target AlexNetDuel, Huber loss weighted by importance
//! weights, Adam on the trainable parameters only (the step itself is in `step`).
//!
//! For lastK with caching, states enter as the frozen trunk's features and only the head runs
//! forward and backward — for the online and the target network alike, since their frozen
//! parts are the same weights. Without caching (the paper's path) every step runs the whole
//! network on the frames.
//!
//! A step may run in the background ([`Learner::start_train`] / [`Learner::finish_train`]):
//! acting keeps the weights from before it until it is finished, at a point the caller
//! chooses, so a run stays the same for a seed however the threads are scheduled.

use std::sync::Arc;

use anyhow::{bail, Result};
use burn::prelude::*;

use super::adam::FusedAdam;
use super::aux_depth::AuxDepth;
use super::learner_thread::LearnerThread;
use super::replay::Batch;
pub use super::step::TrainStats;
use super::step::{ShareBoard, StepContext, Trainable};
use crate::model::{frames_to_tensor, q_values, tensor_values, AlexNetDuel, NetSpec, TrainType};
use crate::rl::RlConfig;

/// Where the trainable state is: here, or with a step on the learner's thread.
enum Slot {
    Ready(Box<Trainable>),
    /// With the step's shares, which the acting thread takes too when it comes to wait.
    InFlight(Option<Arc<ShareBoard>>),
    /// A step's thread panicked and took the state with it.
    Lost,
}

impl Slot {
    /// The trainable state, when no step holds it (a method of the slot alone, so that the
    /// step context beside it can be read meanwhile).
    fn ready(&mut self) -> Result<&mut Trainable> {
        match self {
            Slot::Ready(t) => Ok(t),
            Slot::InFlight(_) => bail!("a training step is in flight: finish it first"),
            Slot::Lost => bail!("a training step failed and lost the learner's state"),
        }
    }
}

pub struct Learner {
    ctx: StepContext,
    train_type: TrainType,
    slot: Slot,
    /// Started with the first background step.
    thread: Option<LearnerThread>,
    /// Cells per side of the auxiliary depth map, when training with one.
    aux_grid: Option<usize>,
    pub updates: u64,
}

/// Q-values of a batch of frames, with their trunk features when cached.
pub struct Evaluation {
    pub q: Vec<f32>,
    pub features: Vec<f32>,
}

impl Learner {
    /// `model` may live on any device; it is moved to the autodiff version of `device` and
    /// frozen as `train_type` says.
    pub fn new(
        model: AlexNetDuel,
        spec: NetSpec,
        train_type: TrainType,
        cfg: &RlConfig,
        device: &Device,
    ) -> Result<Self> {
        let dev = device.clone().inner();
        let ad = dev.clone().autodiff();
        let online = model.to_device(&dev).train().freeze_for(train_type);
        let inference = online.valid();
        let target = inference.clone();
        let optim = FusedAdam::init(cfg.adam_beta1, cfg.adam_beta2, 1e-8);
        let cut = if cfg.cache_frozen {
            train_type.frozen_fc_levels()
        } else {
            None
        };
        let feature_dim = cut.and_then(|_| spec.feature_dim(train_type)).unwrap_or(0);
        Ok(Learner {
            ctx: StepContext {
                spec,
                cfg: cfg.clone(),
                cut,
                feature_dim,
                inference,
                target,
                ad,
                dev,
            },
            train_type,
            slot: Slot::Ready(Box::new(Trainable {
                online,
                optim,
                aux: None,
            })),
            thread: None,
            aux_grid: None,
            updates: 0,
        })
    }

    /// Adds the auxiliary depth loss (`weight` times the mean squared error of a `grid` x
    /// `grid` depth map predicted from the flattened convolutions). Only where the
    /// convolutions train: e2e.
    pub fn with_aux_depth(mut self, grid: usize, weight: f32, seed: u64) -> Result<Self> {
        if self.train_type != TrainType::E2e {
            bail!(
                "the auxiliary depth loss shapes the convolutions, which {} keeps frozen",
                self.train_type
            );
        }
        let c = &self.ctx;
        let aux = AuxDepth::new(
            c.spec.flat(),
            grid,
            weight,
            seed,
            (c.cfg.adam_beta1, c.cfg.adam_beta2),
            &c.ad,
        );
        self.slot.ready()?.aux = Some(aux);
        self.aux_grid = Some(grid);
        Ok(self)
    }

    /// Cells per side of the auxiliary depth map each stored frame needs (None: no aux loss).
    pub fn aux_grid(&self) -> Option<usize> {
        self.aux_grid
    }

    pub fn train_type(&self) -> TrainType {
        self.train_type
    }

    pub fn spec(&self) -> &NetSpec {
        &self.ctx.spec
    }

    pub fn device(&self) -> &Device {
        &self.ctx.dev
    }

    /// Width of the cached features per frame (0 without caching).
    pub fn feature_dim(&self) -> usize {
        self.ctx.feature_dim
    }

    /// The online weights without autodiff: with a step in flight, those from before it.
    pub fn model(&self) -> &AlexNetDuel {
        &self.ctx.inference
    }

    /// Number of tensors the optimizer keeps state for (frozen parameters have none).
    pub fn optimizer_state_tensors(&self) -> Result<usize> {
        match &self.slot {
            Slot::Ready(t) => Ok(t.optim.to_record().len()),
            _ => bail!("a training step is in flight"),
        }
    }

    /// Q-values (and cached trunk features) of frames: one pass serves both acting and storing.
    pub fn evaluate(&self, frames: &[&[u8]]) -> Result<Evaluation> {
        let c = &self.ctx;
        let [h, w] = c.spec.input;
        match c.cut {
            Some(cut) => {
                let x = frames_to_tensor(frames, w, h, &c.dev);
                let f = c.inference.trunk(x, cut);
                let q = c.inference.head(f.clone(), cut);
                Ok(Evaluation {
                    q: tensor_values(q)?,
                    features: tensor_values(f)?,
                })
            }
            None => Ok(Evaluation {
                q: q_values(&c.inference, frames, w, h, &c.dev)?,
                features: vec![],
            }),
        }
    }

    /// Double-DQN targets: r + gamma * Q_target(s', argmax_a' Q_online(s', a')), r at a crash.
    pub fn targets(&self, batch: &Batch) -> Result<Vec<f32>> {
        self.ctx.targets(batch)
    }

    /// One gradient step on a batch, here and now; returns the loss and |TD| per sample.
    pub fn train_step(&mut self, batch: &Batch) -> Result<TrainStats> {
        let t = self.slot.ready()?;
        let stats = self.ctx.train(t, batch)?;
        self.ctx.inference.refresh_from(&t.online, self.train_type);
        self.updates += 1;
        Ok(stats)
    }

    /// Starts a gradient step on `batch` on the learner's thread (started with the first).
    /// Acting keeps the current weights until [`finish_train`](Self::finish_train).
    pub fn start_train(&mut self, batch: Batch) -> Result<()> {
        if self.in_flight() {
            bail!("a training step is already in flight");
        }
        let thread = match &self.thread {
            Some(t) => t,
            None => self.thread.insert(LearnerThread::spawn()?),
        };
        let Slot::Ready(t) = std::mem::replace(&mut self.slot, Slot::Lost) else {
            bail!("a training step failed and lost the learner's state");
        };
        let board = self.ctx.board(&t, &batch).map(Arc::new);
        // On an error the state went down with the thread: the slot stays Lost.
        thread.start((self.ctx.clone(), t, batch, board.clone()))?;
        self.slot = Slot::InFlight(board);
        Ok(())
    }

    /// Finishes the step in flight, if any, and takes its weights; returns its report and
    /// the batch it trained on (for the priorities). This thread takes the step's shares
    /// that no thread has begun, and then waits for the rest.
    pub fn finish_train(&mut self) -> Result<Option<(TrainStats, Batch)>> {
        if !self.in_flight() {
            return Ok(None);
        }
        if let Slot::InFlight(Some(b)) = std::mem::replace(&mut self.slot, Slot::Lost) {
            b.help();
        }
        let thread = self
            .thread
            .as_ref()
            .expect("a step in flight has its thread");
        let (t, batch, stats) = thread.finish()?;
        self.ctx.inference.refresh_from(&t.online, self.train_type);
        self.slot = Slot::Ready(t);
        self.updates += 1;
        Ok(Some((stats?, batch)))
    }

    /// Takes the shares of the step in flight that no thread has begun, and returns once
    /// they are done (not waiting for the rest). Called as soon as a step starts, this lets
    /// the learner's thread sum and apply the gradients while this thread flies the steps
    /// before the next turn, instead of both waiting on each other in turn.
    pub fn help_train(&self) {
        if let Slot::InFlight(Some(b)) = &self.slot {
            b.help();
        }
    }

    /// Whether a step is running on its thread.
    pub fn in_flight(&self) -> bool {
        matches!(self.slot, Slot::InFlight(_))
    }

    /// A replay-like batch of `n` random frames (and their trunk features when caching), for
    /// profiling and tests: the same shapes and work as a sampled batch.
    pub fn synthetic_batch(&self, n: usize, seed: u64) -> Result<Batch> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let fb = 3 * self.ctx.spec.input[0] * self.ctx.spec.input[1];
        let mut b = Batch {
            states: (0..n * fb).map(|_| rng.random()).collect(),
            next_states: (0..n * fb).map(|_| rng.random()).collect(),
            ..Default::default()
        };
        b.features = self
            .evaluate(&b.states.chunks(fb).collect::<Vec<_>>())?
            .features;
        b.next_features = self
            .evaluate(&b.next_states.chunks(fb).collect::<Vec<_>>())?
            .features;
        if let Some(g) = self.aux_grid() {
            b.aux = (0..n * g * g).map(|_| rng.random()).collect();
        }
        b.slots = (0..n).collect();
        b.weights = vec![1.0; n];
        b.actions = (0..n).map(|i| (i % self.ctx.spec.actions) as u16).collect();
        b.rewards = (0..n).map(|i| i as f32 * 0.1).collect();
        b.not_done = (0..n).map(|i| (i % 3 != 0) as u8 as f32).collect();
        Ok(b)
    }

    /// Copies the online network into the target network (finish a step in flight first).
    pub fn sync_target(&mut self) -> Result<()> {
        self.slot.ready()?;
        self.ctx.target = self.ctx.inference.clone();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{device_for, Backend};

    fn weights(m: &AlexNetDuel) -> Vec<f32> {
        m.weight_values().concat()
    }

    /// A learner of `tt` on Flex from the network seeded with `seed`.
    fn learner(cfg: &crate::config::Config, seed: u64, tt: TrainType) -> Learner {
        let spec = cfg.net_spec().unwrap();
        let dev = device_for(Backend::Flex).unwrap();
        Learner::new(
            AlexNetDuel::init(&spec, seed, &dev),
            spec,
            tt,
            &cfg.rl,
            &dev,
        )
        .unwrap()
    }

    /// `steps` steps here, each `share` a step's outcome from the state and batch, the
    /// inference copy refreshed after each as the learner does; their reports and the weights.
    fn steps_with(
        l: &mut Learner,
        batch: &Batch,
        steps: usize,
        step: impl Fn(&StepContext, &mut Trainable, &Batch) -> TrainStats,
    ) -> (Vec<TrainStats>, Vec<f32>) {
        let mut stats = vec![];
        for _ in 0..steps {
            let t = l.slot.ready().unwrap();
            stats.push(step(&l.ctx, t, batch));
            l.ctx.inference.refresh_from(&t.online, l.train_type);
        }
        (stats, weights(l.model()))
    }

    /// Equal up to float rounding (relative 1e-4).
    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() <= 1e-4 * a.abs().max(b.abs()).max(1e-3)
    }

    /// The largest difference between two sets of weights.
    fn worst(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max)
    }

    /// A step cut into shares is the step on the whole batch: the same loss, |TD| and new
    /// weights up to float rounding, with and without the auxiliary loss.
    #[test]
    fn a_step_in_shares_is_the_step_on_the_whole_batch() {
        let cfg = crate::config::Config::load("tiny", &[]).unwrap();
        let spec = cfg.net_spec().unwrap();
        let dev = device_for(Backend::Flex).unwrap();
        for aux in [false, true] {
            let run = |k: usize| {
                let mut l = learner(&cfg, 3, TrainType::E2e);
                if aux {
                    l = l.with_aux_depth(3, 0.5, 9).unwrap();
                }
                let batch = l.synthetic_batch(20, 4).unwrap();
                steps_with(&mut l, &batch, 2, |c, t, b| c.train_in(t, b, k).unwrap())
            };
            let (whole, w1) = run(1);
            let (shared, w3) = run(3);
            for (a, b) in whole.iter().zip(&shared) {
                assert!(close(a.loss, b.loss), "loss {} vs {}", a.loss, b.loss);
                assert_eq!(a.aux_loss.is_some(), aux);
                if let (Some(x), Some(y)) = (a.aux_loss, b.aux_loss) {
                    assert!(close(x, y), "aux loss {x} vs {y}");
                }
                assert_eq!(a.td_abs.len(), 20);
                assert!(a.td_abs.iter().zip(&b.td_abs).all(|(x, y)| close(*x, *y)));
            }
            assert_ne!(
                w1,
                weights(&AlexNetDuel::init(&spec, 3, &dev)),
                "weights moved"
            );
            let worst = worst(&w1, &w3);
            assert!(worst < 1e-5, "weights differ by {worst}");
        }
    }

    /// Between steps the acting network reads the trained head's weights where they lie, so
    /// a cached step values s and s′ in one pass over them; the target network's are its own.
    #[test]
    fn between_steps_the_acting_head_is_the_trained_one() {
        use crate::model::head_slices::Head;
        let cfg = crate::config::Config::load("tiny", &[]).unwrap();
        let mut l = learner(&cfg, 7, TrainType::Last(2));
        let batch = l.synthetic_batch(20, 8).unwrap();
        l.train_step(&batch).unwrap();
        let cut = l.ctx.cut.expect("last2 caches the trunk");
        let (inference, target) = (l.ctx.inference.clone(), l.ctx.target.clone());
        let online = Head::of(&l.slot.ready().unwrap().online, cut).unwrap();
        assert!(online.shares_weights(&Head::of(&inference, cut).unwrap()));
        assert!(!online.shares_weights(&Head::of(&target, cut).unwrap()));
    }

    /// A cached head's step without burn's graph is the step burn's graph takes: the same
    /// loss, |TD| and new weights up to float rounding, for every lastK, with the TD clip and
    /// either reduction, over steps where the online and target networks part.
    #[test]
    fn a_cached_heads_step_in_slices_is_the_step_through_burns_graph() {
        let dev = device_for(Backend::Flex).unwrap();
        let settings: [&[&str]; 2] = [
            &[],
            &["rl.td_clip=0.5", "rl.reduction=sum", "rl.huber_delta=0.3"],
        ];
        for over in settings {
            let over: Vec<String> = over.iter().map(|s| s.to_string()).collect();
            let cfg = crate::config::Config::load("tiny", &over).unwrap();
            let spec = cfg.net_spec().unwrap();
            for tt in [TrainType::Last(2), TrainType::Last(3), TrainType::Last(4)] {
                let run = |graph: bool| {
                    let mut l = learner(&cfg, 7, tt);
                    let mut batch = l.synthetic_batch(20, 8).unwrap();
                    batch.weights = (0..20).map(|i| 0.5 + i as f32 / 40.0).collect();
                    steps_with(&mut l, &batch, 3, |c, t, b| {
                        let share = if graph {
                            c.share(&t.online, None, b, b.len())
                        } else {
                            c.cached_share(t, b).expect("a cached head on Flex")
                        };
                        c.apply(t, vec![share]).unwrap()
                    })
                };
                let ((graph, w_graph), (slices, w_slices)) = (run(true), run(false));
                for (a, b) in graph.iter().zip(&slices) {
                    assert!(
                        close(a.loss, b.loss),
                        "{tt} {over:?}: loss {} vs {}",
                        a.loss,
                        b.loss
                    );
                    assert!(
                        a.td_abs.iter().zip(&b.td_abs).all(|(x, y)| close(*x, *y)),
                        "{tt}: |TD|"
                    );
                }
                let init = weights(&AlexNetDuel::init(&spec, 7, &dev));
                let moved = w_graph.iter().zip(&init).filter(|(a, b)| a != b).count();
                assert!(moved > 0, "{tt}: the head's weights moved");
                let worst = worst(&w_graph, &w_slices);
                assert!(worst < 1e-6, "{tt} {over:?}: weights differ by {worst}");
            }
        }
    }

    /// In the background the step's shares are taken by the learner's thread and by the
    /// thread that comes to finish it; the step is the same, bit for bit, as one here.
    #[test]
    fn a_step_whose_shares_the_waiting_thread_takes_is_the_step_here() {
        let cfg = crate::config::Config::load("tiny", &[]).unwrap();
        let new = || learner(&cfg, 5, TrainType::E2e);
        let (mut here, mut behind) = (new(), new());
        let batch = here.synthetic_batch(24, 6).unwrap();
        assert!(here.ctx.shares(batch.len()) > 1, "a step of several shares");
        for _ in 0..3 {
            let a = here.train_step(&batch).unwrap();
            behind.start_train(batch.clone()).unwrap();
            assert!(behind.in_flight());
            let (b, _) = behind
                .finish_train()
                .unwrap()
                .expect("a step was in flight");
            assert_eq!(a.loss.to_bits(), b.loss.to_bits());
            assert_eq!(a.td_abs, b.td_abs);
        }
        assert_eq!(weights(here.model()), weights(behind.model()));
        assert_eq!(behind.updates, 3);
    }
}
