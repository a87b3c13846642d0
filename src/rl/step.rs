//! One Double-DQN training step, apart from the learner that owns it: what it reads (the
//! networks as they were when it started, the settings) and what it changes (the online
//! network, Adam's state, the auxiliary head), so it can run on a thread of its own while
//! the drones fly on the weights before it.

use anyhow::Result;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;

use burn::module::{ModuleVisitor, Param};
use burn::nn::Linear;

use super::aux_depth::{AuxDepth, AuxLoss};
use super::replay::Batch;
use crate::model::{frames_to_tensor, in_parallel, tensor_values, AlexNetDuel, Board, NetSpec};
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
        let (q_online, q_target) = (tensor_values(q_online)?, tensor_values(q_target)?);
        let a = self.spec.actions;
        Ok((0..n)
            .map(|i| {
                let row = &q_online[i * a..(i + 1) * a];
                let best = argmax(row);
                batch.rewards[i] + self.cfg.gamma * batch.not_done[i] * q_target[i * a + best]
            })
            .collect())
    }

    /// How many shares a batch of `n` is cut into, each trained on its own thread with the
    /// kernels inline: two when the whole network runs on frames and each share gets at
    /// least [`MIN_SHARE`] rows. At small sizes the fork-join of every small op costs more
    /// than it gains and a share per core does not; at the paper preset's they are even. A
    /// cached head is too small to share. The count depends on the batch alone, so a seed
    /// fixes the step whatever the number of threads.
    pub(super) fn shares(&self, n: usize) -> usize {
        if self.cut.is_none() && n >= 2 * MIN_SHARE {
            2
        } else {
            1
        }
    }

    /// One gradient step on a batch; returns the loss and |TD| per sample. The loss is the
    /// sum of the shares' losses (each scaled to the whole batch), its gradient the sum of
    /// theirs, added in share order.
    pub fn train(&self, t: &mut Trainable, batch: &Batch) -> Result<TrainStats> {
        self.train_in(t, batch, self.shares(batch.len()))
    }

    /// [`train`](Self::train) with the batch cut into `k` shares.
    pub fn train_in(&self, t: &mut Trainable, batch: &Batch, k: usize) -> Result<TrainStats> {
        let shares = if k == 1 {
            let aux = t.aux.as_ref().map(|a| (a.spec(), a.head()));
            vec![self
                .cached_share(t, batch)
                .unwrap_or_else(|| self.share(&t.online, aux, batch, batch.len()))]
        } else {
            in_parallel(self.share_items(t, batch, k), |one| one())
        };
        self.apply(t, shares)
    }

    /// The step's shares on a board any thread may take them from (the learner's thread,
    /// and the acting thread once it waits for the step); None when the step is one share.
    pub fn board(&self, t: &Trainable, batch: &Batch) -> Option<ShareBoard> {
        let k = self.shares(batch.len());
        (k > 1).then(|| Board::new(self.share_items(t, batch, k)))
    }

    /// [`train`](Self::train) with the shares of `board` (from [`board`](Self::board) on
    /// the same state and batch), when there is one.
    pub fn train_on(
        &self,
        t: &mut Trainable,
        batch: &Batch,
        board: Option<&ShareBoard>,
    ) -> Result<TrainStats> {
        match board {
            Some(b) => self.apply(t, b.finish()),
            None => self.train(t, batch),
        }
    }

    /// A step's `k` shares as work that owns what it reads, each with its own copy of the
    /// trained networks' graph.
    fn share_items(&self, t: &Trainable, batch: &Batch, k: usize) -> Vec<ShareItem> {
        let n = batch.len();
        let aux = t.aux.as_ref().map(|a| a.spec());
        (0..k)
            .map(|i| {
                let part = batch.rows(i * n / k..(i + 1) * n / k);
                let online = t.online.clone().fork(&self.ad);
                let head = t.aux.as_ref().map(|a| a.fork(&self.ad));
                let ctx = self.clone();
                Box::new(move || ctx.share(&online, aux.zip(head.as_ref()), &part, n)) as ShareItem
            })
            .collect()
    }

    /// The shares' losses and gradients, summed in share order, applied to `t`.
    pub(super) fn apply(
        &self,
        t: &mut Trainable,
        shares: Vec<Result<Share>>,
    ) -> Result<TrainStats> {
        let mut shares = shares.into_iter().collect::<Result<Vec<_>>>()?;
        let loss = shares.iter().map(|s| s.loss).sum();
        let aux_loss = t
            .aux
            .as_ref()
            .map(|_| shares.iter().filter_map(|s| s.aux_loss).sum());
        let td_abs = shares
            .iter()
            .flat_map(|s| s.td_abs.iter().copied())
            .collect();
        if let Some(a) = &mut t.aux {
            let g = shares.iter_mut().filter_map(|s| s.aux.take()).collect();
            let g = sum_grads(a.head(), g);
            a.step(self.cfg.lr, g);
        }
        let g = shares.into_iter().map(|s| s.online).collect();
        let grads = sum_grads(&t.online, g);
        let online = std::mem::replace(&mut t.online, self.inference.clone());
        t.online = t.optim.step(self.cfg.lr, online, grads);
        Ok(TrainStats {
            loss,
            aux_loss,
            td_abs,
        })
    }

    /// What the rows of `part` contribute to the step on a batch of `total`: the loss of
    /// those rows scaled to the batch, and its gradients with respect to `online` (and the
    /// auxiliary `head`).
    pub(super) fn share(
        &self,
        online: &AlexNetDuel,
        aux: Option<(AuxLoss, &Linear)>,
        part: &Batch,
        total: usize,
    ) -> Result<Share> {
        let n = part.len();
        let y = self.targets(part)?;
        let (q, aux_loss) = match aux {
            Some((spec, head)) => {
                let flat = online.trunk(self.frames(part, false, &self.ad), 0);
                let l = spec
                    .mse(head, flat.clone(), &part.aux, &self.ad)
                    .mul_scalar(n as f32 / total as f32);
                (online.head(flat, 0), Some((l, spec.weight)))
            }
            None => (self.forward_states(online, part, false, &self.ad), None),
        };
        let actions: Vec<i64> = part.actions.iter().map(|&a| a as i64).collect();
        let idx = Tensor::<2, Int>::from_data(TensorData::new(actions, [n, 1]), &self.ad);
        let q_a: Tensor<1> = q.gather(1, idx).reshape([n]);
        let y_t = Tensor::<1>::from_data(TensorData::new(y.clone(), [n]), &self.ad);
        let q_vals = tensor_values(q_a.clone())?;
        let td_abs: Vec<f32> = q_vals.iter().zip(&y).map(|(q, y)| (q - y).abs()).collect();
        let mut td = q_a - y_t;
        if self.cfg.td_clip > 0.0 {
            td = td.clamp(-self.cfg.td_clip, self.cfg.td_clip);
        }
        let d = self.cfg.huber_delta;
        let abs = td.abs();
        let quad = abs.clone().clamp_max(d);
        let huber = quad.clone().powi_scalar(2).mul_scalar(0.5) + (abs - quad).mul_scalar(d);
        let w = Tensor::<1>::from_data(TensorData::new(part.weights.clone(), [n]), &self.ad);
        let weighted = (huber * w).sum();
        let loss = match self.cfg.reduction {
            Reduction::Sum => weighted,
            Reduction::Mean => weighted.div_scalar(total as f32),
        };
        let loss_value = tensor_values(loss.clone())?[0];
        let (loss, aux_value) = match aux_loss {
            Some((l, weight)) => {
                let v = tensor_values(l.clone())?[0];
                (loss + l.mul_scalar(weight), Some(v))
            }
            None => (loss, None),
        };
        let mut grads = loss.backward();
        let aux_grads = aux.map(|(_, head)| GradientsParams::from_module(&mut grads, head));
        Ok(Share {
            online: GradientsParams::from_grads(grads, online),
            aux: aux_grads,
            loss: loss_value,
            aux_loss: aux_value,
            td_abs,
        })
    }
}

/// One share's work, ready for whichever thread takes it.
type ShareItem = Box<dyn FnOnce() -> Result<Share> + Send>;

/// A step's shares, for the learner's thread and whoever waits for it.
pub(super) type ShareBoard = Board<Result<Share>>;

/// Fewest rows worth a share of their own.
const MIN_SHARE: usize = 8;

/// What one share of a batch contributes to a step.
pub(super) struct Share {
    online: GradientsParams,
    aux: Option<GradientsParams>,
    loss: f32,
    aux_loss: Option<f32>,
    td_abs: Vec<f32>,
}

/// Without Flex every step goes through burn's graph.
#[cfg(not(feature = "flex"))]
impl StepContext {
    fn cached_share(&self, _: &Trainable, _: &Batch) -> Option<Result<Share>> {
        None
    }
}

impl Share {
    /// A share of the online network's gradients alone (no auxiliary head).
    pub(super) fn of(online: GradientsParams, loss: f32, td_abs: Vec<f32>) -> Share {
        Share {
            online,
            aux: None,
            loss,
            aux_loss: None,
            td_abs,
        }
    }
}

/// The gradients of `module`'s parameters summed over `parts`, in order.
fn sum_grads<M: Module>(module: &M, parts: Vec<GradientsParams>) -> GradientsParams {
    struct Sum {
        parts: Vec<GradientsParams>,
        out: GradientsParams,
    }
    impl ModuleVisitor for Sum {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let mut acc: Option<Tensor<D>> = None;
            for p in &mut self.parts {
                if let Some(g) = p.remove::<D>(param.id) {
                    acc = Some(match acc {
                        Some(a) => a + g,
                        None => g,
                    });
                }
            }
            if let Some(a) = acc {
                self.out.register(param.id, a);
            }
        }
    }
    let mut sum = Sum {
        parts,
        out: GradientsParams::new(),
    };
    module.visit(&mut sum);
    sum.out
}
