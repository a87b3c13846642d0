//! Adam as one pass over each parameter: the moments, the bias correction and the update in a
//! single loop spread over the cores, where burn's Adam makes about ten whole-tensor passes on
//! one, a large share of a paper-scale e2e step. Burn's formula, its operations in its order
//! (no fused multiply-add) and its state type (`AdamState`), so checkpoints and records do not
//! change. One step is added: gradients and moments too small to matter are flushed to zero
//! first (`TINY_GRAD`, `TINY_MOMENT`), so the floats are burn's wherever none is that small,
//! and within the bounds given there where one is.

// The AVX2 and AVX-512 updates are called behind `simd::level`'s check of what the CPU has.
#![allow(unsafe_code)]

use burn::optim::{
    Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::prelude::*;

use crate::model::{on_flex, par_for_each, tensor_values, HostValues};
#[cfg(target_arch = "x86_64")]
use navrl_kernels::simd::Level;

/// Elements a thread takes at a time; a function of nothing but this constant, so results
/// never depend on the thread count (they would not anyway: every element is independent).
const CHUNK: usize = 1 << 16;

/// Below these the moments and gradients count as zero, so that no operation meets or makes a
/// subnormal float: x86 takes a slow microcode assist for each, and the first moment of a unit
/// whose gradient stopped decays through that range for about 150 steps (b1 = 0.9), with an
/// assist per element per step. The update is at most `lr * m1 / ((1 - b1^t) * eps)` (eps =
/// 1e-8), so a first moment dropped below `TINY_MOMENT` moves a weight by less than
/// `1e-22 * lr / (1 - b1^t)`, and a gradient dropped below `TINY_GRAD`, whose share of the
/// first moment is below `1e-15 * (1 - b1)`, by less than `1e-7 * lr`. A second moment (or a
/// gradient's square) dropped likewise takes less than 1e-15 off the divisor, whose eps term
/// is `eps * sqrt(1 - b2^t)`.
const TINY_MOMENT: f32 = 1e-30;
const TINY_GRAD: f32 = 1e-15;

fn flush(x: f32, tiny: f32) -> f32 {
    if x.abs() < tiny {
        0.0
    } else {
        x
    }
}

/// One step's constants of the update.
struct Moments {
    b1: f32,
    b2: f32,
    factor: f32,
    eps: f32,
    lr: f32,
}

impl Moments {
    /// The update of one chunk, the weights `p` read and their new values written over the
    /// gradient `g` (each element read before it is written), in the widest vectors the CPU
    /// has: the loop is bound by its square root and division, which AVX-512 does 16 lanes at
    /// a time against SSE's 4. Every width runs this one loop, flushes included, with no fused
    /// multiply-add, so every width gives the same floats.
    fn update(&self, g: &mut [f32], p: &[f32], m1: &mut [f32], m2: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        {
            let level = navrl_kernels::simd::level();
            if level >= Level::Avx512 {
                // SAFETY: `simd::level` is never above what the CPU has: here AVX-512F.
                return unsafe { self.update_avx512(g, p, m1, m2) };
            }
            if level >= Level::Avx2 {
                // SAFETY: `simd::level` is never above what the CPU has: here AVX2.
                return unsafe { self.update_avx2(g, p, m1, m2) };
            }
        }
        self.update_with(g, p, m1, m2)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn update_avx512(&self, g: &mut [f32], p: &[f32], m1: &mut [f32], m2: &mut [f32]) {
        self.update_with(g, p, m1, m2)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn update_avx2(&self, g: &mut [f32], p: &[f32], m1: &mut [f32], m2: &mut [f32]) {
        self.update_with(g, p, m1, m2)
    }

    #[inline(always)]
    fn update_with(&self, g: &mut [f32], p: &[f32], m1: &mut [f32], m2: &mut [f32]) {
        let n = g.len();
        let (p, m1, m2) = (&p[..n], &mut m1[..n], &mut m2[..n]);
        let (b1, b2) = (self.b1, self.b2);
        for i in 0..n {
            let gi = flush(g[i], TINY_GRAD);
            m1[i] = flush(m1[i], TINY_MOMENT) * b1 + gi * (1.0 - b1);
            m2[i] = flush(m2[i], TINY_MOMENT) * b2 + gi * gi * (1.0 - b2);
            g[i] = p[i] - (m1[i] * self.factor) / (m2[i].sqrt() + self.eps) * self.lr;
        }
    }
}

#[derive(Clone)]
pub struct FusedAdam {
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    /// Burn's Adam, for tensors off the CPU backend (no host round trip) or not f32.
    fallback: Adam,
}

impl FusedAdam {
    /// The optimizer with navrl's settings (no weight decay, no AMSGrad, no clipping).
    pub fn init(beta_1: f32, beta_2: f32, epsilon: f32) -> ModuleOptimizer {
        let fallback = AdamConfig::new()
            .with_beta_1(beta_1)
            .with_beta_2(beta_2)
            .with_epsilon(epsilon)
            .build();
        ModuleOptimizer::from(FusedAdam {
            beta_1,
            beta_2,
            epsilon,
            fallback,
        })
    }
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let device = tensor.device();
        if !on_flex(&device) || tensor.dtype() != burn::tensor::DType::F32 {
            return self.fallback.step(lr, tensor, grad, state);
        }
        // The weights read where they lie: the acting network shares their buffer, so taking
        // them as a Vec copied it first (2 MB for fc9, a pass as long as the update). The new
        // ones go where the gradient was, which the step owns and reads once: a buffer of
        // their own was one more pass over the memory (zeroing it) and one more to write.
        let Some(p) = HostValues::of(&tensor) else {
            return self.fallback.step(lr, tensor, grad, state);
        };
        let shape = tensor.shape();
        let n = shape.num_elements();
        let (time, m1, m2) = match state {
            Some(s) => (
                s.momentum.time + 1,
                tensor_values(s.momentum.moment_1).ok(),
                tensor_values(s.momentum.moment_2).ok(),
            ),
            None => (1, Some(vec![0.0; n]), Some(vec![0.0; n])),
        };
        let (Some(mut g), Some(mut m1), Some(mut m2)) = (tensor_values(grad).ok(), m1, m2) else {
            unreachable!("f32 tensors on the CPU backend read back as f32")
        };
        let (b1, b2) = (self.beta_1, self.beta_2);
        let bc2 = (1.0 - b2.powi(time as i32)).sqrt();
        let factor = bc2 / (1.0 - b1.powi(time as i32));
        let eps = self.epsilon * bc2;
        let lr = lr as f32;
        let c = Moments {
            b1,
            b2,
            factor,
            eps,
            lr,
        };
        let work: Vec<_> = g
            .chunks_mut(CHUNK)
            .zip(p.values().chunks(CHUNK))
            .zip(m1.chunks_mut(CHUNK))
            .zip(m2.chunks_mut(CHUNK))
            .collect();
        par_for_each(work, 8 * n, |(((g, p), m1), m2)| c.update(g, p, m1, m2));
        let tensor =
            |v: Vec<f32>| Tensor::<D>::from_data(TensorData::new(v, shape.clone()), &device);
        let state = AdamState::new(AdaptiveMomentumState::new(time, tensor(m1), tensor(m2)));
        (tensor(g), Some(state))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

#[cfg(test)]
mod tests {
    use burn::optim::GradientsParams;
    use rand::SeedableRng;

    use super::*;
    use crate::model::seeded_linear;

    /// Three steps of a linear layer under both optimizers, from the same weights and data.
    #[test]
    fn fused_adam_takes_burns_adam_steps() {
        let dev = Device::flex().autodiff();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let start = seeded_linear(&mut rng, 70_000, 3, &dev);
        let read = |l: &burn::nn::Linear| l.weight.val().into_data().try_to_vec::<f32>().unwrap();
        let before = read(&start);
        let x = Tensor::<2>::random([4, 70_000], burn::tensor::Distribution::Default, &dev);
        let mut ours = (start.clone(), FusedAdam::init(0.9, 0.999, 1e-8));
        let burns = AdamConfig::new()
            .with_beta_1(0.9)
            .with_beta_2(0.999)
            .with_epsilon(1e-8);
        let mut theirs = (start, burns.init());
        for _ in 0..3 {
            for (layer, optim) in [&mut ours, &mut theirs] {
                let loss = layer.forward(x.clone()).powi_scalar(2).sum();
                let grads = GradientsParams::from_grads(loss.backward(), &*layer);
                *layer = optim.step(1e-3, layer.clone(), grads);
            }
        }
        let (a, b) = (read(&ours.0), read(&theirs.0));
        assert!(
            a.iter().zip(&before).all(|(x, y)| x != y),
            "every weight moves"
        );
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-6 * y.abs().max(1.0), "{x} vs {y}");
        }
        assert_eq!(ours.1.to_record().len(), theirs.1.to_record().len());
    }

    /// The scalar, AVX2 and AVX-512 updates of one chunk (an odd length, so every path has a
    /// tail) give the same floats.
    #[test]
    fn every_vector_width_updates_to_the_same_floats() {
        let moments = Moments {
            b1: 0.9,
            b2: 0.999,
            factor: 0.37,
            eps: 1e-8,
            lr: 1e-3,
        };
        let n = 1003;
        let wave = |f: f32| (0..n).map(|i| (i as f32 * f).sin()).collect::<Vec<f32>>();
        let run = |cap| {
            let (p, mut m1, mut m2) = (wave(0.1), wave(0.2), wave(0.3));
            m2.iter_mut().for_each(|v| *v = v.abs());
            let mut g: Vec<f32> = wave(0.7).iter().map(|v| v * 1e-2).collect();
            navrl_kernels::simd::capped(cap, || moments.update(&mut g, &p, &mut m1, &mut m2));
            (g, m1, m2)
        };
        let scalar = run(navrl_kernels::simd::Level::Scalar);
        for cap in navrl_kernels::simd::Level::ALL {
            assert!(run(cap) == scalar, "{cap:?} differs from the scalar update");
        }
    }

    #[test]
    fn moments_of_a_silent_gradient_reach_zero_without_passing_through_subnormals() {
        let dev = Device::flex();
        let adam = FusedAdam {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
            fallback: AdamConfig::new().build(),
        };
        let t = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [4]), &dev);
        let mut p = t(vec![0.5; 4]);
        let mut state = None;
        let mut m1_seen = vec![];
        for step in 0..1200 {
            let g = match step {
                0 => vec![1e-3, -2e-2, 1e-16, 3.0],
                _ => vec![0.0, 0.0, 0.0, 1e-3],
            };
            let (np, ns) = adam.step(1e-3, p, t(g), state);
            p = np;
            let s = ns.expect("a state");
            let m1 = tensor_values(s.momentum.moment_1.clone()).expect("f32");
            let m2 = tensor_values(s.momentum.moment_2.clone()).expect("f32");
            assert!(
                m1.iter().chain(&m2).all(|v| !v.is_subnormal()),
                "step {step}: {m1:?} {m2:?}"
            );
            m1_seen = m1;
            state = Some(s);
        }
        assert_eq!(&m1_seen[..3], &[0.0; 3], "silent moments end at zero");
        assert!(m1_seen[3] > 0.0, "a live gradient keeps its moment");
    }
}
