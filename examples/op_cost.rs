//! Where an e2e training step goes, op by op: each convolution (with its ReLU), each max-pool
//! and each fc level of both streams, timed forward (inference and autodiff) and backward at
//! the batch size of training, then the whole `train_step` beside the sum of its ops:
//! `cargo run --release --example op_cost -- cpu [key=value ...]`.

use std::time::Instant;

use burn::prelude::*;
use burn::tensor::activation::relu;
use navrl::config::Config;
use navrl::model::{conv2d_relu, device_of, linear, max_pool2d, AlexNetDuel, TrainType, FC_LEVELS};
use navrl::rl::Learner;

/// Mean milliseconds of `f` over `n` runs after one warm-up.
fn ms(n: u32, mut f: impl FnMut()) -> f64 {
    f();
    let t = Instant::now();
    for _ in 0..n {
        f();
    }
    t.elapsed().as_secs_f64() * 1e3 / n as f64
}

/// Forces the computation of `t` (backends may be lazy).
fn sync<const D: usize>(t: &Tensor<D>) {
    let _ = t.clone().sum().into_data();
}

fn main() -> anyhow::Result<()> {
    navrl::model::keep_large_blocks();
    let preset = std::env::args().nth(1).unwrap_or_else(|| "cpu".into());
    let overrides: Vec<String> = std::env::args().skip(2).collect();
    let cfg = Config::load(&preset, &overrides)?;
    let spec = cfg.net_spec()?;
    let dev = device_of(&cfg.model)?;
    let ad = dev.clone().autodiff();
    let b = cfg.rl.batch;
    let n = 10;
    let net = AlexNetDuel::init(&spec, 1, &ad);
    let [h, w] = spec.input;
    let mut x: Tensor<4> = Tensor::random([b, 3, h, w], burn::tensor::Distribution::Default, &ad);
    println!(
        "# {preset}: batch {b}, input 3x{h}x{w}, {} backend",
        cfg.model.backend
    );
    println!("| op | output | fwd (ms) | fwd autodiff (ms) | bwd (ms) |\n|---|---|---:|---:|---:|");
    let mut total = (0.0, 0.0, 0.0);
    let mut row = |name: &str, dims: String, t: (f64, f64, f64)| {
        println!("| {name} | {dims} | {:.2} | {:.2} | {:.2} |", t.0, t.1, t.2);
        total = (total.0 + t.0, total.1 + t.1, total.2 + t.2);
    };
    // Each op on its real input: forward without autodiff, forward recorded, and the backward
    // of a sum over its output (its input's gradient and its parameters').
    let time_op = |input: &Tensor<4>,
                   grad_in: bool,
                   op_plain: &dyn Fn(Tensor<4>) -> Tensor<4>,
                   op: &dyn Fn(Tensor<4>) -> Tensor<4>| {
        let plain = input.clone().inner();
        let fwd = ms(n, || sync(&op_plain(plain.clone())));
        let leaf = || {
            let t = input.clone().detach();
            if grad_in {
                t.require_grad()
            } else {
                t
            }
        };
        let fwd_ad = ms(n, || sync(&op(leaf())));
        let both = ms(n, || {
            let g = op(leaf()).sum().backward();
            drop(g);
        });
        (fwd, fwd_ad, (both - fwd_ad).max(0.0))
    };
    let plain_net = net.valid();
    for (i, (conv, c)) in net.convs.iter().zip(&spec.convs).enumerate() {
        let f = |t: Tensor<4>| conv2d_relu(conv, t);
        let g = |t: Tensor<4>| conv2d_relu(&plain_net.convs[i], t);
        let t = time_op(&x, i > 0, &g, &f);
        x = f(x.detach());
        row(
            &format!("conv{} + relu", i + 1),
            format!("{:?}", x.dims()),
            t,
        );
        if c.pool {
            let pool = burn::nn::pool::MaxPool2dConfig::new([3, 3])
                .with_strides([2, 2])
                .init();
            let f = |t: Tensor<4>| max_pool2d(&pool, t);
            let t = time_op(&x, true, &f, &f);
            x = f(x.detach());
            row(&format!("pool{}", i + 1), format!("{:?}", x.dims()), t);
        }
    }
    let flat: Tensor<2> = x.flatten(1, 3);
    let mut streams = (flat.clone(), flat);
    for l in 0..FC_LEVELS {
        let (la, lv) = (&net.adv[l], &net.val[l]);
        let last = l + 1 == FC_LEVELS;
        let f = |(a, v): (Tensor<2>, Tensor<2>)| {
            let (a, v) = (linear(la, a), linear(lv, v));
            if last {
                (a, v)
            } else {
                (relu(a), relu(v))
            }
        };
        let plain = (streams.0.clone().inner(), streams.1.clone().inner());
        let (pa, pv) = (&plain_net.adv[l], &plain_net.val[l]);
        let fwd = ms(n, || {
            let (a, v) = (linear(pa, plain.0.clone()), linear(pv, plain.1.clone()));
            sync(&a);
            sync(&v);
        });
        let leaf = || {
            (
                streams.0.clone().detach().require_grad(),
                streams.1.clone().detach().require_grad(),
            )
        };
        let fwd_ad = ms(n, || {
            let (a, v) = f(leaf());
            sync(&a);
            sync(&v);
        });
        let both = ms(n, || {
            let (a, v) = f(leaf());
            drop((a.sum() + v.sum()).backward());
        });
        streams = f((streams.0.detach(), streams.1.detach()));
        row(
            &format!("fc{} (both streams)", l + 6),
            format!("{:?}", streams.0.dims()),
            (fwd, fwd_ad, (both - fwd_ad).max(0.0)),
        );
    }
    println!(
        "| sum of ops | | {:.2} | {:.2} | {:.2} |",
        total.0, total.1, total.2
    );
    let mut learner = Learner::new(
        AlexNetDuel::init(&spec, 1, &dev),
        spec.clone(),
        TrainType::E2e,
        &cfg.rl,
        &dev,
    )?;
    let batch = learner.synthetic_batch(b, 7)?;
    let step = ms(n, || {
        learner.train_step(&batch).unwrap();
    });
    let targets = ms(n, || {
        learner.targets(&batch).unwrap();
    });
    println!(
        "\ntrain_step (e2e, batch {b}): {step:.2} ms; its two target forwards: {targets:.2} ms; \
         online forward + backward by the ops above: {:.2} ms; the rest (loss, Adam, glue): {:.2} ms",
        total.1 + total.2,
        step - targets - total.1 - total.2
    );
    Ok(())
}
