//! A cached head's training step (lastK on stored trunk features) in plain slices on Flex:
//! the Double-DQN targets, the importance-weighted Huber loss and the gradient of every head
//! layer, through the same fc kernels burn's graph calls. Every layer after the cut trains
//! and its input is a constant, so the step needs no graph to know what to differentiate; on
//! the cpu preset's 69k-parameter last2 head the graph's bookkeeping (a node, checkpoints and
//! a tensor per op, the gradient maps) and the copies between tensors were most of the step,
//! and the learner's thread set the pace of a fine-tune.

use anyhow::{anyhow, Result};
use burn::optim::GradientsParams;
use burn::prelude::*;

use super::replay::Batch;
use super::step::{Share, StepContext, Trainable};
use crate::model::head_slices::{Activations, Head, Layer};
use crate::model::{linear_backward_weight, linear_backward_x};
use crate::rl::{argmax, Reduction};

/// The gradients (weight, bias) of one stream's layers, first to last, given the gradient
/// `dy` of its output; `acts` from [`Head::forward`].
fn backward(layers: &[Layer], acts: &Activations, dy: Vec<f32>, m: usize) -> Vec<[Vec<f32>; 2]> {
    let mut grads = Vec::with_capacity(layers.len());
    let mut dz = dy;
    for (i, l) in layers.iter().enumerate().rev() {
        let x = &acts[i];
        let (dw, db) = linear_backward_weight(x, &dz, m, l.k, l.n);
        if i > 0 {
            let mut dx = linear_backward_x(l.w.values(), &dz, m, l.k, l.n);
            // Through the ReLU on this layer's input: zero where it was cut off.
            for (d, &h) in dx.iter_mut().zip(x) {
                if h <= 0.0 {
                    *d = 0.0;
                }
            }
            dz = dx;
        }
        grads.push([dw, db]);
    }
    grads.reverse();
    grads
}

impl StepContext {
    /// The step's one share on a cached head, computed here without burn's graph: the same
    /// loss, |TD| and gradients as [`StepContext::share`] up to float rounding. None where the
    /// step is not on a cached head on Flex (burn's graph takes it).
    pub(super) fn cached_share(&self, t: &Trainable, batch: &Batch) -> Option<Result<Share>> {
        let cut = self.cut?;
        let online = Head::of(&t.online, cut)?;
        let inference = Head::of(&self.inference, cut)?;
        let target = Head::of(&self.target, cut)?;
        Some(self.share_on(t, cut, [&online, &inference, &target], batch))
    }

    fn share_on(
        &self,
        t: &Trainable,
        cut: usize,
        [online, inference, target]: [&Head; 3],
        batch: &Batch,
    ) -> Result<Share> {
        let n = batch.len();
        let a_n = self.spec.actions;
        // Double DQN: the online network picks s′'s action, the target network values it.
        let (q_next_t, _) = target.forward(&[&batch.next_features], n);
        let (q, [adv, val], q_next) = if online.shares_weights(inference) {
            // The acting network is the trained one between steps: s and s′ in one pass,
            // which reads each weight once for both (the head's weights are out of the cache
            // by the time a step starts, after a frame's 150 MB of fc6).
            let (mut q, mut acts) = online.forward(&[&batch.features, &batch.next_features], 2 * n);
            let q_next = q.split_off(n * a_n);
            for layer in acts.iter_mut().flatten() {
                layer.truncate(layer.len() / 2);
            }
            (q, acts, q_next)
        } else {
            let (q_next, _) = inference.forward(&[&batch.next_features], n);
            let (q, acts) = online.forward(&[&batch.features], n);
            (q, acts, q_next)
        };
        let d = self.cfg.huber_delta;
        let clip = self.cfg.td_clip;
        let scale = match self.cfg.reduction {
            Reduction::Sum => 1.0,
            Reduction::Mean => 1.0 / n as f32,
        };
        let mut td_abs = Vec::with_capacity(n);
        let mut weighted = 0.0f32;
        // dL/dq[i][a_i], the one Q-value of each row the loss reads.
        let mut g = Vec::with_capacity(n);
        for i in 0..n {
            let next = &q_next[i * a_n..(i + 1) * a_n];
            let y = batch.rewards[i]
                + self.cfg.gamma * batch.not_done[i] * q_next_t[i * a_n + argmax(next)];
            let td = q[i * a_n + batch.actions[i] as usize] - y;
            td_abs.push(td.abs());
            let (td, live) = if clip > 0.0 {
                (td.clamp(-clip, clip), td.abs() < clip)
            } else {
                (td, true)
            };
            let quad = td.abs().min(d);
            weighted += (0.5 * quad * quad + d * (td.abs() - quad)) * batch.weights[i];
            g.push(if live {
                batch.weights[i] * td.clamp(-d, d) * scale
            } else {
                0.0
            });
        }
        // q = v + a - mean(a): v takes each row's gradient whole, the advantages theirs
        // less its mean.
        let mut da = vec![0.0; n * a_n];
        for (i, row) in da.chunks_exact_mut(a_n).enumerate() {
            row.iter_mut().for_each(|x| *x = -g[i] / a_n as f32);
            row[batch.actions[i] as usize] += g[i];
        }
        let mut grads = GradientsParams::new();
        let streams = [
            (&t.online.adv, &online.adv, &adv, da),
            (&t.online.val, &online.val, &val, g),
        ];
        for (params, layers, acts, dy) in streams {
            let grads_of = backward(layers, acts, dy, n);
            for ((p, layer), [dw, db]) in params[cut..].iter().zip(layers).zip(grads_of) {
                let bias = p
                    .bias
                    .as_ref()
                    .ok_or_else(|| anyhow!("a head layer without a bias"))?;
                grads.register(p.weight.id, self.grad(dw, [layer.k, layer.n]));
                grads.register(bias.id, self.grad(db, [layer.n]));
            }
        }
        Ok(Share::of(grads, weighted * scale, td_abs))
    }

    fn grad<const D: usize>(&self, v: Vec<f32>, shape: [usize; D]) -> Tensor<D> {
        Tensor::from_data(TensorData::new(v, shape), &self.dev)
    }
}
