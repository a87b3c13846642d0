//! The Double-DQN learner: online and target AlexNetDuel, Huber loss weighted by importance
//! weights, Adam on the trainable parameters only.
//!
//! For lastK with caching, states enter as the frozen trunk's features and only the head runs
//! forward and backward — for the online and the target network alike, since their frozen
//! parts are the same weights. Without caching (the paper's path) every step runs the whole
//! network on the frames.

use anyhow::{anyhow, Result};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;

use super::adam::FusedAdam;
use super::aux_depth::AuxDepth;
use super::replay::Batch;
use crate::model::{frames_to_tensor, AlexNetDuel, NetSpec, TrainType};
use crate::rl::{Reduction, RlConfig};

pub struct Learner {
    spec: NetSpec,
    train_type: TrainType,
    /// Some(cut) when states are cached trunk features at that cut.
    cut: Option<usize>,
    online: AlexNetDuel,
    /// The online network without autodiff, for acting and for Double DQN's argmax.
    inference: AlexNetDuel,
    target: AlexNetDuel,
    optim: ModuleOptimizer,
    ad: Device,
    dev: Device,
    cfg: RlConfig,
    /// The auxiliary depth loss, when this learner trains with one (see `aux_depth`).
    aux: Option<AuxDepth>,
    pub updates: u64,
}

/// What one training step reports.
#[derive(Debug, Clone)]
pub struct TrainStats {
    pub loss: f32,
    /// The auxiliary depth loss (unweighted), when trained with one.
    pub aux_loss: Option<f32>,
    /// |TD error| per sample, for the priorities.
    pub td_abs: Vec<f32>,
}

/// Q-values of a batch of frames, with their trunk features when cached.
pub struct Evaluation {
    pub q: Vec<f32>,
    pub features: Vec<f32>,
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow!("reading a tensor: {e:?}"))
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
        Ok(Learner {
            spec,
            train_type,
            cut,
            online,
            inference,
            target,
            optim,
            ad,
            dev,
            cfg: cfg.clone(),
            aux: None,
            updates: 0,
        })
    }

    /// Adds the auxiliary depth loss (`weight` times the mean squared error of a `grid` x
    /// `grid` depth map predicted from the flattened convolutions). Only where the
    /// convolutions train: e2e.
    pub fn with_aux_depth(mut self, grid: usize, weight: f32, seed: u64) -> Result<Self> {
        if self.train_type != TrainType::E2e {
            anyhow::bail!(
                "the auxiliary depth loss shapes the convolutions, which {} keeps frozen",
                self.train_type
            );
        }
        let betas = (self.cfg.adam_beta1, self.cfg.adam_beta2);
        self.aux = Some(AuxDepth::new(
            self.spec.flat(),
            grid,
            weight,
            seed,
            betas,
            &self.ad,
        ));
        Ok(self)
    }

    /// Cells per side of the auxiliary depth map each stored frame needs (None: no aux loss).
    pub fn aux_grid(&self) -> Option<usize> {
        self.aux.as_ref().map(|a| a.grid)
    }

    pub fn train_type(&self) -> TrainType {
        self.train_type
    }

    pub fn spec(&self) -> &NetSpec {
        &self.spec
    }

    pub fn device(&self) -> &Device {
        &self.dev
    }

    /// Width of the cached features per frame (0 without caching).
    pub fn feature_dim(&self) -> usize {
        self.cut
            .and_then(|_| self.spec.feature_dim(self.train_type))
            .unwrap_or(0)
    }

    /// The current online weights, without autodiff.
    pub fn model(&self) -> &AlexNetDuel {
        &self.inference
    }

    /// Number of tensors the optimizer keeps state for (frozen parameters have none).
    pub fn optimizer_state_tensors(&self) -> usize {
        self.optim.to_record().len()
    }

    /// Q-values (and cached trunk features) of frames: one pass serves both acting and storing.
    pub fn evaluate(&self, frames: &[&[u8]]) -> Result<Evaluation> {
        let [h, w] = self.spec.input;
        let x = frames_to_tensor(frames, w, h, &self.dev);
        match self.cut {
            Some(cut) => {
                let f = self.inference.trunk(x, cut);
                let q = self.inference.head(f.clone(), cut);
                Ok(Evaluation {
                    q: to_vec(q)?,
                    features: to_vec(f)?,
                })
            }
            None => Ok(Evaluation {
                q: to_vec(self.inference.forward(x))?,
                features: vec![],
            }),
        }
    }

    /// Q-values of a batch's states (s' when `next`) on `model`: from cached features when
    /// caching, else a full forward pass over the frames.
    fn forward_states(
        &self,
        model: &AlexNetDuel,
        batch: &Batch,
        next: bool,
        device: &Device,
    ) -> Tensor<2> {
        let n = batch.len();
        match self.cut {
            Some(cut) => {
                let d = self.feature_dim();
                let src = if next {
                    &batch.next_features
                } else {
                    &batch.features
                };
                model.head(
                    Tensor::from_data(TensorData::new(src.clone(), [n, d]), device),
                    cut,
                )
            }
            None => model.forward(self.frames(batch, next, device)),
        }
    }

    /// A batch's state frames (s' when `next`) as network input on `device`.
    fn frames(&self, batch: &Batch, next: bool, device: &Device) -> Tensor<4> {
        let [h, w] = self.spec.input;
        let src = if next {
            &batch.next_states
        } else {
            &batch.states
        };
        let frames: Vec<&[u8]> = src.chunks_exact(3 * h * w).collect();
        frames_to_tensor(&frames, w, h, device)
    }

    /// Double-DQN targets: r + gamma * Q_target(s', argmax_a' Q_online(s', a')), r at a crash.
    pub fn targets(&self, batch: &Batch) -> Result<Vec<f32>> {
        let n = batch.len();
        // s' enters both networks: standardise its frames once.
        let (q_online, q_target) = match self.cut {
            Some(_) => (
                self.forward_states(&self.inference, batch, true, &self.dev),
                self.forward_states(&self.target, batch, true, &self.dev),
            ),
            None => {
                let x = self.frames(batch, true, &self.dev);
                (self.inference.forward(x.clone()), self.target.forward(x))
            }
        };
        let (q_online, q_target) = (to_vec(q_online)?, to_vec(q_target)?);
        let a = self.spec.actions;
        Ok((0..n)
            .map(|i| {
                let row = &q_online[i * a..(i + 1) * a];
                let best = argmax(row);
                batch.rewards[i] + self.cfg.gamma * batch.not_done[i] * q_target[i * a + best]
            })
            .collect())
    }

    /// One gradient step on a batch; returns the loss and |TD| per sample.
    pub fn train_step(&mut self, batch: &Batch) -> Result<TrainStats> {
        let n = batch.len();
        let y = self.targets(batch)?;
        let (q, aux_loss) = match &self.aux {
            Some(aux) => {
                let flat = self.online.trunk(self.frames(batch, false, &self.ad), 0);
                let aux_loss = aux.loss(flat.clone(), &batch.aux, &self.ad);
                (self.online.head(flat, 0), Some((aux_loss, aux.weight)))
            }
            None => (
                self.forward_states(&self.online, batch, false, &self.ad),
                None,
            ),
        };
        let actions: Vec<i64> = batch.actions.iter().map(|&a| a as i64).collect();
        let idx = Tensor::<2, Int>::from_data(TensorData::new(actions, [n, 1]), &self.ad);
        let q_a: Tensor<1> = q.gather(1, idx).reshape([n]);
        let y_t = Tensor::<1>::from_data(TensorData::new(y.clone(), [n]), &self.ad);
        let q_vals = to_vec(q_a.clone())?;
        let td_abs: Vec<f32> = q_vals.iter().zip(&y).map(|(q, y)| (q - y).abs()).collect();
        let mut td = q_a - y_t;
        if self.cfg.td_clip > 0.0 {
            td = td.clamp(-self.cfg.td_clip, self.cfg.td_clip);
        }
        let d = self.cfg.huber_delta;
        let abs = td.abs();
        let quad = abs.clone().clamp_max(d);
        let huber = quad.clone().powi_scalar(2).mul_scalar(0.5) + (abs - quad).mul_scalar(d);
        let w = Tensor::<1>::from_data(TensorData::new(batch.weights.clone(), [n]), &self.ad);
        let weighted = huber * w;
        let loss = match self.cfg.reduction {
            Reduction::Sum => weighted.sum(),
            Reduction::Mean => weighted.mean(),
        };
        let loss_value = to_vec(loss.clone())?[0];
        let (loss, aux_value) = match aux_loss {
            Some((l, weight)) => {
                let v = to_vec(l.clone())?[0];
                (loss + l.mul_scalar(weight), Some(v))
            }
            None => (loss, None),
        };
        let mut grads = loss.backward();
        if let Some(aux) = &mut self.aux {
            aux.step(self.cfg.lr, &mut grads);
        }
        let grads = GradientsParams::from_grads(grads, &self.online);
        let online = std::mem::replace(&mut self.online, self.inference.clone());
        self.online = self.optim.step(self.cfg.lr, online, grads);
        self.inference = self.online.valid();
        self.updates += 1;
        Ok(TrainStats {
            loss: loss_value,
            aux_loss: aux_value,
            td_abs,
        })
    }

    /// A replay-like batch of `n` random frames (and their trunk features when caching), for
    /// profiling and tests: the same shapes and work as a sampled batch.
    pub fn synthetic_batch(&self, n: usize, seed: u64) -> Result<Batch> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let fb = 3 * self.spec.input[0] * self.spec.input[1];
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
        b.actions = (0..n).map(|i| (i % self.spec.actions) as u16).collect();
        b.rewards = (0..n).map(|i| i as f32 * 0.1).collect();
        b.not_done = (0..n).map(|i| (i % 3 != 0) as u8 as f32).collect();
        Ok(b)
    }

    /// Copies the online network into the target network.
    pub fn sync_target(&mut self) {
        self.target = self.inference.clone();
    }
}

pub fn argmax(row: &[f32]) -> usize {
    row.iter()
        .enumerate()
        .fold(0, |best, (i, &v)| if v > row[best] { i } else { best })
}
