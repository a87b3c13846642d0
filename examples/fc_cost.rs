//! What the fc kernels cost at the shapes a training step and acting give them, forward and
//! both adjoints, with the GFLOP/s each reaches:
//! `cargo run --release --example fc_cost -- [rounds]` (threads from `NAVRL_THREADS`).

use std::time::Instant;

use navrl::model::{linear_backward_weight, linear_backward_x, linear_forward};

/// The median milliseconds of `f` over `rounds` runs after one warm-up.
fn median_ms(rounds: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..rounds)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    navrl::model::keep_large_blocks();
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    println!("threads {}", navrl::model::kernel_threads());
    // The paper head's levels at a training share (32 rows) and acting (1 row), and the cpu
    // preset's narrow ones.
    let shapes = [
        ("fc6 x32", 32, 9216, 2048),
        ("fc7 x32", 32, 2048, 1024),
        ("fc8 x32", 32, 1024, 1024),
        ("fc9 x32", 32, 1024, 512),
        ("fc10 x32", 32, 512, 25),
        ("value x32", 32, 512, 1),
        ("fc6 x16", 16, 9216, 2048),
        ("fc9 x16", 16, 1024, 512),
        ("cpu fc x32", 32, 256, 128),
    ];
    println!(
        "{:<12} {:>10} {:>8} {:>10} {:>8} {:>10} {:>8}",
        "layer", "fwd ms", "GFLOP/s", "dW ms", "GFLOP/s", "dX ms", "GFLOP/s"
    );
    // `FC_ONLY=fc9` times only the layers whose name holds it.
    let only = std::env::var("FC_ONLY").unwrap_or_default();
    for (name, m, k, n) in shapes.into_iter().filter(|s| s.0.contains(&only)) {
        let x: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let w: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.13).cos() * 0.01).collect();
        let b = vec![0.1; n];
        let dy: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.7).sin()).collect();
        let flops = 2.0 * (m * k * n) as f64;
        let gf = |ms: f64| flops / ms / 1e6;
        let f = median_ms(rounds, || {
            std::hint::black_box(linear_forward(&x, &w, &b, m, k, n));
        });
        let dw = median_ms(rounds, || {
            std::hint::black_box(linear_backward_weight(&x, &dy, m, k, n));
        });
        let dx = median_ms(rounds, || {
            std::hint::black_box(linear_backward_x(&w, &dy, m, k, n));
        });
        println!(
            "{name:<12} {f:>10.3} {:>8.1} {dw:>10.3} {:>8.1} {dx:>10.3} {:>8.1}",
            gf(f),
            gf(dw),
            gf(dx)
        );
    }
}
