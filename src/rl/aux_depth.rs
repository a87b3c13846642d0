//! The meta phase's auxiliary depth loss: a linear head on the flattened convolutions predicts
//! the normalised depth of each cell of the action grid, beside the Q-loss. The Q-loss alone
//! shapes the convolutions to the meta rooms' values; a lastK fine-tune then has to fly an
//! unseen room on features it cannot change. The depth of every direction is what any room
//! asks of them. The head is used in training only and is not part of the Q-network.

use burn::nn::Linear;
use burn::optim::{GradientsParams, ModuleOptimizer};

use super::adam::FusedAdam;
use burn::prelude::*;
use burn::tensor::Gradients;
use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::model::seeded_linear;

pub struct AuxDepth {
    head: Linear,
    optim: ModuleOptimizer,
    /// Cells per side of the depth map (the action grid's N).
    pub grid: usize,
    /// Factor on the mean squared error, added to the Q-loss.
    pub weight: f32,
}

impl AuxDepth {
    /// A head from `features` flattened convolution outputs, on the autodiff device `ad`.
    pub fn new(
        features: usize,
        grid: usize,
        weight: f32,
        seed: u64,
        betas: (f32, f32),
        ad: &Device,
    ) -> Self {
        let mut rng = StdRng::seed_from_u64(seed ^ 0xDE97A);
        AuxDepth {
            head: seeded_linear(&mut rng, features, grid * grid, ad),
            optim: FusedAdam::init(betas.0, betas.1, 1e-8),
            grid,
            weight,
        }
    }

    pub fn cells(&self) -> usize {
        self.grid * self.grid
    }

    /// Mean squared error of the predicted depth maps of `flat` [n, features] against
    /// `targets` (n maps, row-major).
    pub fn loss(&self, flat: Tensor<2>, targets: &[f32], ad: &Device) -> Tensor<1> {
        let n = flat.dims()[0];
        let y = Tensor::<2>::from_data(TensorData::new(targets.to_vec(), [n, self.cells()]), ad);
        (self.head.forward(flat) - y).powi_scalar(2).mean()
    }

    /// One Adam step of the head on its share of a backward pass.
    pub fn step(&mut self, lr: f64, grads: &mut Gradients) {
        let g = GradientsParams::from_module(grads, &self.head);
        let head = self.head.clone();
        self.head = self.optim.step(lr, head, g);
    }
}
