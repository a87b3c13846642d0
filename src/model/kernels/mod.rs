//! The network's convolutions and max-pools on the default CPU backend: im2row + gemm and
//! a pool that keeps its argmax, spread over the cores, behind a burn backend extension with
//! their own backward passes. Other backends (libtorch, CUDA) keep burn's ops.

#[cfg(feature = "flex")]
mod flex;
mod conv;
mod gemm;
mod pool;
mod threads;

use burn::nn::conv::Conv2d;
use burn::nn::pool::MaxPool2d;
use burn::nn::PaddingConfig2d;
use burn::prelude::*;
use burn::tensor::activation::relu;

pub use threads::{set_threads, threads};

/// Whether a tensor lives on Flex (with or without autodiff), where these kernels run.
#[cfg(feature = "flex")]
fn on_flex(x: &burn::backend::DispatchTensor) -> bool {
    use burn::backend::DispatchTensorKind;
    match &x.kind {
        DispatchTensorKind::Flex(_) => true,
        DispatchTensorKind::Autodiff(inner) => matches!(**inner, DispatchTensorKind::Flex(_)),
        #[allow(unreachable_patterns)]
        _ => false,
    }
}

/// `relu(conv.forward(x))`, through navrl's kernels when `x` lives on Flex and the layer is
/// one they cover (symmetric explicit padding, no dilation, one group, a bias).
pub fn conv2d_relu(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    #[cfg(feature = "flex")]
    if let (Some(params), Some(bias)) = (flex_params(conv), &conv.bias) {
        use burn::backend::Dispatch;
        let x = x.into_dispatch();
        if !on_flex(&x) {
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

/// `pool.forward(x)` for a square window without padding or dilation, through navrl's kernel
/// on Flex.
pub fn max_pool2d(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    #[cfg(feature = "flex")]
    {
        let [k, k2] = pool.kernel_size;
        let [s, s2] = pool.stride;
        let square = k == k2 && s == s2 && pool.dilation == [1, 1];
        if square && matches!(pool.padding, PaddingConfig2d::Valid) && !pool.ceil_mode {
            use burn::backend::Dispatch;
            let x = x.into_dispatch();
            if !on_flex(&x) {
                return pool.forward(Tensor::from_dispatch(x));
            }
            return Tensor::from_dispatch(<Dispatch as flex::FastConv>::navrl_max_pool2d(x, k, s));
        }
    }
    pool.forward(x)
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
