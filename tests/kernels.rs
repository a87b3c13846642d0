//! navrl's CPU kernels (convolution with its ReLU, max-pool, fully connected) against burn's
//! own ops on the same backend: outputs and the gradients of every input, over shapes with
//! strides, padding, odd sizes, one image and several.

use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Linear, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::{Distribution, Gradients};
use navrl::model::{conv2d_relu, linear, max_pool2d};

fn device() -> Device {
    Device::flex().autodiff()
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32")
}

fn close(what: &str, ours: Vec<f32>, theirs: Vec<f32>) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
    let scale = theirs.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        assert!(
            (a - b).abs() <= 1e-4 * scale,
            "{what}[{i}]: navrl {a} vs burn {b} (scale {scale})"
        );
    }
}

fn param<const D: usize>(shape: [usize; D], dev: &Device) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::random(shape, Distribution::Uniform(-0.5, 0.5), dev))
}

/// `t`'s gradient in both backward passes, compared.
fn same_grad<const D: usize>(what: &str, t: &Tensor<D>, ours: &Gradients, theirs: &Gradients) {
    close(
        what,
        values(t.grad(ours).expect("a gradient")),
        values(t.grad(theirs).expect("a gradient")),
    );
}

/// A weighted sum of `y`, so every output element gets its own gradient.
fn loss<const D: usize>(y: Tensor<D>, seed: &Tensor<D>) -> Tensor<1> {
    (y * seed.clone()).sum()
}

#[test]
fn convolution_with_relu_matches_burn_forward_and_backward() {
    let dev = device();
    // (input [b, c, h, w], out channels, kernel, stride, pad)
    for (x_shape, out, k, s, p) in [
        ([2, 3, 23, 19], 5, 8, 4, 0),
        ([3, 4, 9, 11], 6, 3, 1, 1),
        ([1, 5, 7, 7], 4, 5, 2, 2),
        ([9, 2, 6, 5], 3, 3, 2, 1),
        ([2, 16, 7, 7], 8, 3, 1, 1),
    ] {
        let conv = Conv2d {
            weight: param([out, x_shape[1], k, k], &dev),
            bias: Some(param([out], &dev)),
            stride: [s, s],
            kernel_size: [k, k],
            dilation: [1, 1],
            groups: 1,
            padding: PaddingConfig2d::Explicit(p, p, p, p),
        };
        let x = Tensor::<4>::random(x_shape, Distribution::Default, &dev).require_grad();
        let theirs = relu(conv.forward(x.clone()));
        let ours = conv2d_relu(&conv, x.clone());
        assert_eq!(ours.dims(), theirs.dims(), "{x_shape:?}");
        let seed = Tensor::random(ours.dims(), Distribution::Default, &dev);
        close("y", values(ours.clone()), values(theirs.clone()));
        let (g1, g2) = (loss(ours, &seed).backward(), loss(theirs, &seed).backward());
        same_grad("dx", &x, &g1, &g2);
        same_grad("dw", &conv.weight.val(), &g1, &g2);
        same_grad("db", &conv.bias.as_ref().expect("bias").val(), &g1, &g2);
    }
}

#[test]
fn max_pool_matches_burn_forward_and_backward() {
    let dev = device();
    for (shape, k, s) in [
        ([2, 3, 15, 15], 3, 2),
        ([1, 4, 8, 9], 3, 2),
        ([3, 2, 7, 6], 2, 2),
    ] {
        let pool: MaxPool2d = MaxPool2dConfig::new([k, k]).with_strides([s, s]).init();
        let x = Tensor::<4>::random(shape, Distribution::Default, &dev).require_grad();
        let (ours, theirs) = (max_pool2d(&pool, x.clone()), pool.forward(x.clone()));
        let seed = Tensor::random(ours.dims(), Distribution::Default, &dev);
        close("y", values(ours.clone()), values(theirs.clone()));
        let (g1, g2) = (loss(ours, &seed).backward(), loss(theirs, &seed).backward());
        same_grad("dx", &x, &g1, &g2);
    }
}

#[test]
fn fully_connected_matches_burn_forward_and_backward() {
    let dev = device();
    for (m, k, n) in [(32, 300, 70), (1, 9, 5), (7, 1000, 130)] {
        let layer = Linear {
            weight: param([k, n], &dev),
            bias: Some(param([n], &dev)),
        };
        let x = Tensor::<2>::random([m, k], Distribution::Default, &dev).require_grad();
        let (ours, theirs) = (linear(&layer, x.clone()), layer.forward(x.clone()));
        let seed = Tensor::random([m, n], Distribution::Default, &dev);
        close("y", values(ours.clone()), values(theirs.clone()));
        let (g1, g2) = (loss(ours, &seed).backward(), loss(theirs, &seed).backward());
        same_grad("dx", &x, &g1, &g2);
        same_grad("dw", &layer.weight.val(), &g1, &g2);
        same_grad("db", &layer.bias.as_ref().expect("bias").val(), &g1, &g2);
    }
}

#[test]
fn without_autodiff_the_kernels_give_the_same_outputs() {
    let ad = device();
    let dev = Device::flex();
    let conv = Conv2d {
        weight: param([4, 3, 8, 8], &ad),
        bias: Some(param([4], &ad)),
        stride: [4, 4],
        kernel_size: [8, 8],
        dilation: [1, 1],
        groups: 1,
        padding: PaddingConfig2d::Explicit(0, 0, 0, 0),
    };
    let x = Tensor::<4>::random([2, 3, 32, 32], Distribution::Default, &ad);
    let tracked = conv2d_relu(&conv, x.clone());
    let plain = conv2d_relu(&conv.valid(), x.inner());
    assert_eq!(plain.device(), dev);
    assert_eq!(values(tracked), values(plain));
}

/// Large enough (over 2M multiply-adds a convolution) that the kernels fork.
#[test]
fn results_do_not_depend_on_the_number_of_threads() {
    let dev = device();
    let conv = Conv2d {
        weight: param([16, 3, 5, 5], &dev),
        bias: Some(param([16], &dev)),
        stride: [2, 2],
        kernel_size: [5, 5],
        dilation: [1, 1],
        groups: 1,
        padding: PaddingConfig2d::Explicit(1, 1, 1, 1),
    };
    let layer = Linear {
        weight: param([16 * 14 * 14, 7], &dev),
        bias: Some(param([7], &dev)),
    };
    let x = Tensor::<4>::random([17, 3, 29, 29], Distribution::Default, &dev).require_grad();
    // This thread's own count: other tests in the binary set the process's as they load configs.
    let run = |threads: usize| {
        navrl_kernels::with_threads(threads, || {
            assert_eq!(navrl::model::kernel_threads(), threads);
            let y = linear(&layer, conv2d_relu(&conv, x.clone()).flatten(1, 3));
            let g = y.clone().sum().backward();
            let w = conv.weight.val();
            (
                values(y),
                values(x.grad(&g).expect("grad")),
                values(w.grad(&g).expect("grad")),
                values(layer.weight.val().grad(&g).expect("grad")),
            )
        })
    };
    let one = run(1);
    let (two, three) = (run(2), run(3));
    assert!(one == two, "1 and 2 threads differ");
    assert!(one == three, "1 and 3 threads differ");
}
