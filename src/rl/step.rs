//! One Double-DQN training step, apart from the learner that owns it: what it reads (the
//! networks as they were when it started, the settings) and what it changes (the online
//! network, Adam's state, the auxiliary head), so it can run on a thread of its own while
//! the drones fly on the weights before it.

use anyhow::{anyhow, Result};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;

use super::aux_depth::AuxDepth;
use super::replay::Batch;
use crate::model::{frames_to_tensor, AlexNetDuel, NetSpec};
use crate::rl::{argmax, Reduction, RlConfig};

/// What one training step reports.
#[derive(Debug, Clone)]
pub struct TrainStats {
    pub loss: f32,
    /// The auxiliary depth loss (unweighted), when trained with one.
    pub aux_loss: Option<f32>,
    /// |TD error| per sample, for the priorities.
    pub td_abs: Vec<f32>,
}

/// What a training step changes.
pub(super) struct Trainable {
    pub online: AlexNetDuel,
    pub optim: ModuleOptimizer,
    /// The auxiliary depth loss, when this learner trains with one (see `aux_depth`).
    pub aux: Option<AuxDepth>,
}

/// What a training step reads: cheap to clone (the networks share their weights).
#[derive(Clone)]
pub(super) struct StepContext {
    pub spec: NetSpec,
    pub cfg: RlConfig,
    /// Some(cut) when states are cached trunk features at that cut.
    pub cut: Option<usize>,
    /// Width of the cached features per frame (0 without caching).
    pub feature_dim: usize,
    /// The online network without autodiff, for acting and for Double DQN's argmax.
    pub inference: AlexNetDuel,
    pub target: AlexNetDuel,
    pub ad: Device,
    pub dev: Device,
}

pub(super) fn to_vec<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow!("reading a tensor: {e:?}"))
}

impl StepContext {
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
                let d = self.feature_dim;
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
    pub fn train(&self, t: &mut Trainable, batch: &Batch) -> Result<TrainStats> {
        let n = batch.len();
        let y = self.targets(batch)?;
        let (q, aux_loss) = match &t.aux {
            Some(aux) => {
                let flat = t.online.trunk(self.frames(batch, false, &self.ad), 0);
                let aux_loss = aux.loss(flat.clone(), &batch.aux, &self.ad);
                (t.online.head(flat, 0), Some((aux_loss, aux.weight)))
            }
            None => (self.forward_states(&t.online, batch, false, &self.ad), None),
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
        if let Some(aux) = &mut t.aux {
            aux.step(self.cfg.lr, &mut grads);
        }
        let grads = GradientsParams::from_grads(grads, &t.online);
        let online = std::mem::replace(&mut t.online, self.inference.clone());
        t.online = t.optim.step(self.cfg.lr, online, grads);
        Ok(TrainStats {
            loss: loss_value,
            aux_loss: aux_value,
            td_abs,
        })
    }
}
