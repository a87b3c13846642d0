//! The meta phase's auxiliary depth loss: a linear head on the flattened convolutions predicts
//! the normalised depth of each cell of the action grid, beside the Q-loss. The Q-loss alone
//! shapes the convolutions to the meta rooms' values; a lastK fine-tune then has to fly an
//! unseen room on features it cannot change. The depth of every direction is what any room
//! asks of them. The head is used in training only and is not part of the Q-network.

use burn::nn::Linear;
use burn::optim::{GradientsParams, ModuleOptimizer};

use super::adam::FusedAdam;
use burn::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::model::seeded_linear;

/// The auxiliary loss's shape and weight.
#[derive(Debug, Clone, Copy)]
pub struct AuxLoss {
    pub cells: usize,
    /// Factor on the mean squared error, added to the Q-loss.
    pub weight: f32,
}

impl AuxLoss {
    /// Mean squared error of `head`'s depth maps of `flat` [n, features] against `targets`
    /// (n maps, row-major).
    pub fn mse(&self, head: &Linear, flat: Tensor<2>, targets: &[f32], ad: &Device) -> Tensor<1> {
        let n = flat.dims()[0];
        let y = Tensor::<2>::from_data(TensorData::new(targets.to_vec(), [n, self.cells]), ad);
        (head.forward(flat) - y).powi_scalar(2).mean()
    }
}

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

    /// The head as its own autodiff copy (same parameter ids), for one share of a batch.
    pub fn fork(&self, ad: &Device) -> Linear {
        self.head.clone().fork(ad)
    }

    /// What a share of a batch needs to compute the loss (plain data, for other threads).
    pub fn spec(&self) -> AuxLoss {
        AuxLoss {
            cells: self.cells(),
            weight: self.weight,
        }
    }

    /// One Adam step of the head.
    pub fn step(&mut self, lr: f64, grads: GradientsParams) {
        let head = self.head.clone();
        self.head = self.optim.step(lr, head, grads);
    }

    pub fn head(&self) -> &Linear {
        &self.head
    }
}
