//! navrl's CPU kernels: the Q-network's convolutions, max-pools and fully connected layers
//! on burn's Flex backend, behind a burn backend extension with their own backward passes
//! (`flex`; other backends, libtorch and CUDA, keep burn's ops), with the threads they fork
//! over, the vector level they run at ([`simd`]) and the heap policy that keeps their large
//! blocks mapped. navrl reaches them through the functions re-exported here; nothing in this
//! crate knows of navrl.
//!
//! Two paths, by batch size:
//! - A batch (training, a probe's share of drones) takes `conv` (im2row on channels-last
//!   chunks of images, then gemm), `pool` (which keeps its argmax for the backward pass) and
//!   `linear` (gemms cut into blocks of the large dimension).
//! - Acting's few images (plain Flex, no autodiff) take `chain`: the convolutions one after
//!   another on channels-last data, each through `acting`, which lays a layer's weights out
//!   once per weight tensor (kept by `laid_out`) for one of two kernels: `direct`, an implicit
//!   gemm, or, on the paper's conv2-5, `winograd`'s tiles run by `direct`'s. Bias, ReLU and
//!   max-pool run in each block's epilogue, and the output is laid out as the next
//!   convolution's padded input. The fc levels then take `linear`'s straight-read rows
//!   ([`FEW_ROWS`]), which navrl's cached head calls. `acting` alone serves a few images' single
//!   convolution called through burn's ops.
//!
//! The ops fork over the kernels' own workers (`workers`, `threads`), not rayon's pool; a
//! training step's shares sit on a [`Board`] that the learner's thread and the acting thread
//! both take from. Memory: every thread allocates from glibc's main heap, which keeps what it
//! frees ([`keep_large_blocks`], first in `main`), and the weights acting meets every frame
//! move onto 2 MB pages ([`back_with_huge_pages`]). Every op sums in an order fixed by the
//! shapes, so results do not depend on the thread count or the vector level.

#![deny(unsafe_code)]

mod acting;
mod board;
#[cfg(feature = "flex")]
mod chain;
mod conv;
mod direct;
#[cfg(feature = "flex")]
mod flex;
mod gemm;
mod heap;
#[cfg(feature = "flex")]
mod laid_out;
mod layout;
mod linear;
mod local;
pub mod parallel;
mod pool;
pub mod simd;
mod threads;
mod winograd;
mod workers;

use burn::nn::conv::Conv2d;
use burn::nn::pool::MaxPool2d;
use burn::nn::{Linear, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;

pub use board::Board;
pub use heap::{back_with_huge_pages, keep_large_blocks};
/// The fc layer's kernels on slices, for a step that runs outside burn's graph.
pub use linear::{
    backward_weight as linear_backward_weight, backward_x as linear_backward_x,
    forward as linear_forward, FEW_ROWS,
};
pub use threads::{
    for_each as par_for_each, in_parallel, inline as kernels_inline, set_threads, threads,
    with_threads,
};

/// Whether `device` is Flex (with or without autodiff): where navrl's CPU kernels run.
pub fn on_flex(device: &Device) -> bool {
    #[cfg(feature = "flex")]
    {
        device.clone().inner() == Device::flex()
    }
    #[cfg(not(feature = "flex"))]
    {
        let _ = device;
        false
    }
}

/// Whether a tensor lives on Flex (with or without autodiff), where these kernels run.
#[cfg(feature = "flex")]
fn tensor_on_flex(x: &burn::backend::DispatchTensor) -> bool {
    use burn::backend::DispatchTensorKind;
    match &x.kind {
        DispatchTensorKind::Flex(_) => true,
        DispatchTensorKind::Autodiff(inner) => matches!(**inner, DispatchTensorKind::Flex(_)),
        #[allow(unreachable_patterns)]
        _ => false,
    }
}

/// A float tensor's values where they lie on Flex, held without a copy (the handle keeps the
/// tensor alive): what a kernel reads that runs outside burn's ops, such as a cached head's
/// training step. None off Flex, or for a tensor that is not contiguous f32.
#[cfg(feature = "flex")]
pub struct HostValues(burn::backend::flex::FlexTensor);

#[cfg(feature = "flex")]
impl HostValues {
    /// The values under autodiff too (a parameter's, which a step outside the graph reads).
    pub fn of<const D: usize>(t: &Tensor<D>) -> Option<Self> {
        Self::of_dispatch(t.clone().inner().into_dispatch())
    }

    /// The values of a tensor without autodiff only: for a kernel that keeps no graph, so
    /// that a tensor gradients must flow through never takes it.
    pub fn of_plain<const D: usize>(t: &Tensor<D>) -> Option<Self> {
        Self::of_dispatch(t.clone().into_dispatch())
    }

    fn of_dispatch(t: burn::backend::DispatchTensor) -> Option<Self> {
        use burn::backend::{BackendTensor, DispatchTensorKind};
        match t.kind {
            DispatchTensorKind::Flex(BackendTensor::Float(f)) if f.as_slice::<f32>().is_some() => {
                Some(HostValues(f))
            }
            _ => None,
        }
    }

    pub fn values(&self) -> &[f32] {
        self.0
            .as_slice::<f32>()
            .expect("contiguous f32, checked when made")
    }
}

/// `relu(conv.forward(x))`, through navrl's kernels when `x` lives on Flex and the layer is
/// one they cover (symmetric explicit padding, no dilation, one group, a bias).
pub fn conv2d_relu(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    #[cfg(feature = "flex")]
    if let (Some(params), Some(bias)) = (flex_params(conv), &conv.bias) {
        use burn::backend::Dispatch;
        let x = x.into_dispatch();
        if !tensor_on_flex(&x) {
            return relu(conv.forward(Tensor::from_dispatch(x)));
        }
        let y = <Dispatch as flex::FastConv>::navrl_conv2d(
            x,
            conv.weight.val().into_dispatch(),
            bias.val().into_dispatch(),
            params,
        );
        return Tensor::from_dispatch(y);
    }
    relu(conv.forward(x))
}

/// The convolutions of a few images on plain Flex (no autodiff), each with its ReLU and,
/// where `pools` says, `pool` after it, through one chain on channels-last data
/// (`chain.rs`): the last one's output, the floats of [`conv2d_relu`] and [`max_pool2d`]
/// layer by layer. `after` is called after each layer, as navrl's
/// `AlexNetDuel::forward_observed` calls its observer. None where the chain does not apply:
/// more images (training's batches), autodiff, another backend, layers the kernels do not
/// take.
pub fn conv_chain(
    convs: &[Conv2d],
    pools: &[bool],
    pool: &MaxPool2d,
    x: &Tensor<4>,
    after: &mut dyn FnMut(),
) -> Option<Tensor<4>> {
    #[cfg(feature = "flex")]
    {
        let [n, c, h, w] = x.dims();
        if n > acting::FEW_IMAGES || convs.len() != pools.len() {
            return None;
        }
        let values = HostValues::of_plain(x)?;
        let [k, s] = pool_params(pool)?;
        // Each layer's weights (laid out once, then kept by `laid_out`) and bias.
        let mut layers = vec![];
        let mut dims = [1, c, h, w];
        for (conv, &pooled) in convs.iter().zip(pools) {
            let params = flex_params(conv)?;
            let weight = conv.weight.val();
            let (wv, bv) = (
                HostValues::of(&weight)?,
                HostValues::of(&conv.bias.as_ref()?.val())?,
            );
            let g = conv::Geometry::new(dims, weight.dims(), params.stride, params.pad)?;
            let pool = match pooled {
                true => Some(pool::PoolGeometry::new([1, g.c_out, g.oh, g.ow], k, s)?),
                false => None,
            };
            dims = match &pool {
                Some(p) => [1, g.c_out, p.oh, p.ow],
                None => [1, g.c_out, g.oh, g.ow],
            };
            let packed = laid_out::weight(&wv.0, wv.values(), &g);
            layers.push((g, packed, bv, pool));
        }
        let stages: Vec<chain::Stage> = layers
            .iter()
            .map(|(g, packed, bias, pool)| chain::Stage {
                g: *g,
                w: packed,
                bias: bias.values(),
                relu: true,
                pool: *pool,
            })
            .collect();
        let mut y = Vec::with_capacity(n * dims[1..].iter().product::<usize>());
        for (i, image) in values.values().chunks_exact(c * h * w).enumerate() {
            // The observer marks the layers once, as the layer-by-layer path does: the
            // first image's (a per-layer profile runs one).
            let mut quiet = || {};
            let mark: &mut dyn FnMut() = if i == 0 { &mut *after } else { &mut quiet };
            y.extend(chain::forward(&stages, image, threads(), mark));
        }
        let [_, c_out, oh, ow] = dims;
        return Some(Tensor::from_data(
            burn::tensor::TensorData::new(y, [n, c_out, oh, ow]),
            &x.device(),
        ));
    }
    #[allow(unreachable_code)]
    None
}

/// (kernel, stride) of a square pool without padding or dilation: what the kernels take.
fn pool_params(pool: &MaxPool2d) -> Option<[usize; 2]> {
    let [k, k2] = pool.kernel_size;
    let [s, s2] = pool.stride;
    let square = k == k2 && s == s2 && pool.dilation == [1, 1];
    (square && matches!(pool.padding, PaddingConfig2d::Valid) && !pool.ceil_mode).then_some([k, s])
}

/// `pool.forward(x)` for a square window without padding or dilation, through navrl's kernel
/// on Flex.
pub fn max_pool2d(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    #[cfg(feature = "flex")]
    if let Some([k, s]) = pool_params(pool) {
        use burn::backend::Dispatch;
        let x = x.into_dispatch();
        if !tensor_on_flex(&x) {
            return pool.forward(Tensor::from_dispatch(x));
        }
        return Tensor::from_dispatch(<Dispatch as flex::FastConv>::navrl_max_pool2d(x, k, s));
    }
    pool.forward(x)
}

/// `layer.forward(x)` for a batch of feature rows, through navrl's kernel on Flex.
pub fn linear(layer: &Linear, x: Tensor<2>) -> Tensor<2> {
    #[cfg(feature = "flex")]
    if let Some(bias) = &layer.bias {
        use burn::backend::Dispatch;
        let x = x.into_dispatch();
        if !tensor_on_flex(&x) {
            return layer.forward(Tensor::from_dispatch(x));
        }
        let y = <Dispatch as flex::FastConv>::navrl_linear(
            x,
            layer.weight.val().into_dispatch(),
            bias.val().into_dispatch(),
        );
        return Tensor::from_dispatch(y);
    }
    layer.forward(x)
}

#[cfg(feature = "flex")]
fn flex_params(conv: &Conv2d) -> Option<flex::ConvParams> {
    // (top, left, bottom, right)
    let PaddingConfig2d::Explicit(top, left, bottom, right) = conv.padding else {
        return None;
    };
    (conv.dilation == [1, 1] && conv.groups == 1 && top == bottom && left == right).then_some(
        flex::ConvParams {
            stride: conv.stride,
            pad: [top, left],
            relu: true,
        },
    )
}
