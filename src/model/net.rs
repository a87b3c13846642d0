//! AlexNetDuel in burn, backend-independent (the `Device` picks the backend at run time).
//!
//! The forward pass splits at a cut: `trunk` runs the frozen part (convolutions and the first
//! fc levels) and `head` the trainable rest, so a lastK learner can cache trunk outputs and
//! train only the head, while `forward` composes both for the paper's full path.

use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Linear, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::spec::NetSpec;
use super::train_type::TrainType;
use super::train_type::FC_LEVELS;
use navrl_kernels::{conv2d_relu, conv_chain, linear, max_pool2d};

#[derive(Module, Debug)]
pub struct AlexNetDuel {
    pub convs: Vec<Conv2d>,
    /// fc6_a .. fc10_a
    pub adv: Vec<Linear>,
    /// fc6_v .. fc10_v
    pub val: Vec<Linear>,
    pool: MaxPool2d,
    #[module(skip)]
    pools: Vec<bool>,
}

/// Uniform(-1/sqrt(fan_in), 1/sqrt(fan_in)) from our own seeded RNG, so a seed fixes the
/// initial weights on every backend.
fn uniform(rng: &mut StdRng, shape: &[usize], fan_in: usize, device: &Device) -> Tensor<1> {
    let n: usize = shape.iter().product();
    let b = 1.0 / (fan_in as f32).sqrt();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-b..b)).collect();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

/// A fully connected layer `inputs` -> `outputs`, initialised like every navrl layer.
pub fn seeded_linear(rng: &mut StdRng, inputs: usize, outputs: usize, device: &Device) -> Linear {
    let w = uniform(rng, &[inputs, outputs], inputs, device).reshape([inputs, outputs]);
    let b = uniform(rng, &[outputs], inputs, device);
    Linear {
        weight: Param::from_tensor(w),
        bias: Some(Param::from_tensor(b)),
    }
}

impl AlexNetDuel {
    /// Every weight tensor's values in layer order: 5 convs, then (fc_a, fc_v) for fc6..fc10
    /// (what tests compare to tell trained layers from frozen ones).
    pub fn weight_values(&self) -> Vec<Vec<f32>> {
        let values = |t: burn::tensor::TensorData| t.iter::<f32>().collect::<Vec<f32>>();
        let mut out: Vec<Vec<f32>> = self
            .convs
            .iter()
            .map(|c| values(c.weight.val().into_data()))
            .collect();
        for (a, v) in self.adv.iter().zip(&self.val) {
            out.push(values(a.weight.val().into_data()));
            out.push(values(v.weight.val().into_data()));
        }
        out
    }

    /// Every parameter with its name and shape in PyTorch's layout: `convs.{i}.weight`
    /// [out, in, k, k] and `.bias`, then `adv.{l}` and `val.{l}` `.weight` [out, in] (stored
    /// here as [in, out]) and `.bias` for fc6..fc10 (what a PyTorch twin of the network loads).
    pub fn named_weights(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let values = |t: burn::tensor::TensorData| t.iter::<f32>().collect::<Vec<f32>>();
        let mut out = vec![];
        for (i, c) in self.convs.iter().enumerate() {
            let w = c.weight.val();
            out.push((
                format!("convs.{i}.weight"),
                w.dims().to_vec(),
                values(w.into_data()),
            ));
            if let Some(b) = &c.bias {
                let b = b.val();
                out.push((
                    format!("convs.{i}.bias"),
                    b.dims().to_vec(),
                    values(b.into_data()),
                ));
            }
        }
        for (stream, layers) in [("adv", &self.adv), ("val", &self.val)] {
            for (l, lin) in layers.iter().enumerate() {
                let w = lin.weight.val();
                let [i, o] = w.dims();
                let t = values(w.transpose().into_data());
                out.push((format!("{stream}.{l}.weight"), vec![o, i], t));
                if let Some(b) = &lin.bias {
                    let b = b.val();
                    out.push((
                        format!("{stream}.{l}.bias"),
                        b.dims().to_vec(),
                        values(b.into_data()),
                    ));
                }
            }
        }
        out
    }

    pub fn init(spec: &NetSpec, seed: u64, device: &Device) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut ch = 3;
        let mut convs = vec![];
        for c in &spec.convs {
            let fan_in = ch * c.kernel * c.kernel;
            let shape = [c.out, ch, c.kernel, c.kernel];
            let w = uniform(&mut rng, &shape, fan_in, device).reshape(shape);
            let b = uniform(&mut rng, &[c.out], fan_in, device);
            convs.push(Conv2d {
                weight: Param::from_tensor(w),
                bias: Some(Param::from_tensor(b)),
                stride: [c.stride, c.stride],
                kernel_size: [c.kernel, c.kernel],
                dilation: [1, 1],
                groups: 1,
                padding: PaddingConfig2d::Explicit(c.pad, c.pad, c.pad, c.pad),
            });
            ch = c.out;
        }
        let stream = |value: bool, rng: &mut StdRng| -> Vec<Linear> {
            (0..FC_LEVELS)
                .map(|l| {
                    let (i, o) = spec.fc_dims(l, value);
                    seeded_linear(rng, i, o, device)
                })
                .collect()
        };
        let adv = stream(false, &mut rng);
        let val = stream(true, &mut rng);
        AlexNetDuel {
            convs,
            adv,
            val,
            pool: MaxPool2dConfig::new([3, 3]).with_strides([2, 2]).init(),
            pools: spec.convs.iter().map(|c| c.pool).collect(),
        }
    }

    /// Q-values [batch, actions] of standardised images [batch, 3, H, W].
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        self.forward_observed(x, &mut || {})
    }

    /// [`forward`](Self::forward), calling `after` once each layer of
    /// [`NetSpec::layers`](super::NetSpec::layers) is done, in that order (the pools and the
    /// streams' fc levels apart): a per-layer profile times the gaps. CPU backends run each
    /// op when it is called; an asynchronous one would need a sync in `after`.
    pub fn forward_observed(&self, x: Tensor<4>, after: &mut dyn FnMut()) -> Tensor<2> {
        let flat = self.trunk_observed(x, 0, after);
        self.head_observed(flat, 0, after)
    }

    /// The convolutions and the first `cut` fc levels of both streams. For cut 0 the output is
    /// the flattened convolutions; otherwise [A-stream | V-stream] side by side.
    pub fn trunk(&self, x: Tensor<4>, cut: usize) -> Tensor<2> {
        self.trunk_observed(x, cut, &mut || {})
    }

    /// The convolutions (each with its ReLU) and pools one op at a time, `after` called once
    /// each: burn's graph, and the path the chain is held to.
    fn convs_by_layer(&self, x: Tensor<4>, after: &mut dyn FnMut()) -> Tensor<4> {
        let mut x = x;
        for (conv, &pool) in self.convs.iter().zip(&self.pools) {
            x = conv2d_relu(conv, x);
            after();
            if pool {
                x = max_pool2d(&self.pool, x);
                after();
            }
        }
        x
    }

    fn trunk_observed(&self, x: Tensor<4>, cut: usize, after: &mut dyn FnMut()) -> Tensor<2> {
        let x = match conv_chain(&self.convs, &self.pools, &self.pool, &x, after) {
            Some(y) => y,
            None => self.convs_by_layer(x, after),
        };
        let flat: Tensor<2> = x.flatten(1, 3);
        if cut == 0 {
            return flat;
        }
        let (mut a, mut v) = (flat.clone(), flat);
        for l in 0..cut {
            a = relu(linear(&self.adv[l], a));
            after();
            v = relu(linear(&self.val[l], v));
            after();
        }
        Tensor::cat(vec![a, v], 1)
    }

    /// Q-values from trunk features at `cut` (see [`trunk`](Self::trunk)).
    pub fn head(&self, features: Tensor<2>, cut: usize) -> Tensor<2> {
        self.head_observed(features, cut, &mut || {})
    }

    fn head_observed(&self, features: Tensor<2>, cut: usize, after: &mut dyn FnMut()) -> Tensor<2> {
        let (mut a, mut v) = if cut == 0 {
            (features.clone(), features)
        } else {
            let w = features.dims()[1] / 2;
            (features.clone().narrow(1, 0, w), features.narrow(1, w, w))
        };
        for l in cut..FC_LEVELS {
            let last = l + 1 == FC_LEVELS;
            a = linear(&self.adv[l], a);
            if !last {
                a = relu(a);
            }
            after();
            v = linear(&self.val[l], v);
            if !last {
                v = relu(v);
            }
            after();
        }
        let mean = a.clone().mean_dim(1);
        v + a - mean
    }

    /// Stops gradients for everything a train type keeps frozen: its parameters then get no
    /// gradient and no optimizer state.
    pub fn freeze_for(mut self, tt: TrainType) -> Self {
        let Some(cut) = tt.frozen_fc_levels() else {
            return self;
        };
        self.convs = self.convs.into_iter().map(|c| c.no_grad()).collect();
        for l in 0..cut {
            self.adv[l] = self.adv[l].clone().no_grad();
            self.val[l] = self.val[l].clone().no_grad();
        }
        self
    }

    /// These weights (without autodiff) brought up to `online`'s after a step of `tt`: the
    /// layers it trains only, as the frozen ones cannot have moved. Remaking the whole
    /// network, frozen layers included, was work every cached lastK step paid for while both
    /// threads waited.
    pub fn refresh_from(&mut self, online: &AlexNetDuel, tt: TrainType) {
        let Some(cut) = tt.frozen_fc_levels() else {
            *self = online.valid();
            return;
        };
        for l in cut..FC_LEVELS {
            self.adv[l] = online.adv[l].valid();
            self.val[l] = online.val[l].valid();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::model::{device_for, frames_to_tensor, Backend};

    /// The observed forward calls back once per layer of the spec's table and gives the plain
    /// forward's Q-values.
    #[test]
    fn the_observed_forward_marks_every_layer_and_changes_nothing() {
        let dev = device_for(Backend::Flex).unwrap();
        let spec = Config::load("tiny", &[]).unwrap().net_spec().unwrap();
        let net = AlexNetDuel::init(&spec, 3, &dev);
        let [h, w] = spec.input;
        let frame: Vec<u8> = (0..h * w * 3).map(|i| (i * 7 % 253) as u8).collect();
        let x = || frames_to_tensor(&[&frame, &frame], w, h, &dev);
        let mut marks = 0;
        let observed = net.forward_observed(x(), &mut || marks += 1);
        assert_eq!(marks, spec.layers().len());
        let plain: Vec<f32> = net.forward(x()).into_data().try_to_vec().unwrap();
        assert_eq!(observed.into_data().try_to_vec::<f32>().unwrap(), plain);
    }

    /// A few images' convolutions on plain Flex take the chain, with the layer-by-layer
    /// floats bit for bit; under autodiff they do not (gradients need the graph).
    #[test]
    fn acting_takes_the_conv_chain_with_the_layer_by_layer_floats() {
        use navrl_kernels::conv_chain;
        let dev = device_for(Backend::Flex).unwrap();
        let spec = Config::load("tiny", &[]).unwrap().net_spec().unwrap();
        let net = AlexNetDuel::init(&spec, 4, &dev);
        let [h, w] = spec.input;
        let frames: Vec<Vec<u8>> = (0..3)
            .map(|f| (0..h * w * 3).map(|i| ((i + f) * 11 % 249) as u8).collect())
            .collect();
        let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        let x = || frames_to_tensor(&refs, w, h, &dev);
        let chained = conv_chain(&net.convs, &net.pools, &net.pool, &x(), &mut || {})
            .expect("three images on Flex take the chain");
        let y = net.convs_by_layer(x(), &mut || {});
        assert_eq!(chained.dims(), y.dims());
        let (a, b): (Vec<f32>, Vec<f32>) = (
            chained.into_data().try_to_vec().unwrap(),
            y.into_data().try_to_vec().unwrap(),
        );
        assert!(a == b, "the chain's floats differ from the layers'");
        let graph = dev.clone().autodiff();
        let on_graph = AlexNetDuel::init(&spec, 4, &graph);
        let xg = frames_to_tensor(&refs, w, h, &graph);
        assert!(
            conv_chain(
                &on_graph.convs,
                &on_graph.pools,
                &on_graph.pool,
                &xg,
                &mut || {}
            )
            .is_none(),
            "autodiff must keep the graph's ops"
        );
    }
}
