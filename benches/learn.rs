//! Learning-core costs: one training step (batch 32: forward, Huber, backward, Adam) per train
//! type, on the paper's path (full forward through frozen layers) and navrl's cached path
//! (frozen trunk outputs stored with the frames); replay push and batch sampling.
//! `cargo bench --bench learn`; NAVRL_BENCH_PAPER=1 adds the 227-px paper preset (slow);
//! NAVRL_BENCH_BACKEND=tch runs on libtorch (build with `--features tch`, see README), the
//! backend to hold against PyTorch itself (`benches/pytorch_peer.py`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use navrl::config::Config;
use navrl::model::{device_for, AlexNetDuel, TrainType};
use navrl::rl::{Batch, FrameId, Learner, Replay, ReplayConfig, Transition};
use rand::SeedableRng;

fn bench_train_step(c: &mut Criterion) {
    // As the navrl binary runs.
    navrl::model::keep_large_blocks();
    let mut presets = vec!["cpu"];
    if std::env::var_os("NAVRL_BENCH_PAPER").is_some() {
        presets.push("paper");
    }
    let backend = std::env::var("NAVRL_BENCH_BACKEND").unwrap_or_else(|_| "flex".into());
    let dev = device_for(backend.parse().unwrap()).unwrap();
    for preset in presets {
        let cfg = Config::load(preset, &[]).unwrap();
        let spec = cfg.net_spec().unwrap();
        let mut g = c.benchmark_group(format!("train_step_{preset}_{backend}"));
        g.sample_size(10);
        for tt in [
            TrainType::E2e,
            TrainType::Last(4),
            TrainType::Last(3),
            TrainType::Last(2),
        ] {
            for cached in [false, true] {
                if cached && tt == TrainType::E2e {
                    continue;
                }
                let mut rl = cfg.rl.clone();
                rl.cache_frozen = cached;
                let mut learner = Learner::new(
                    AlexNetDuel::init(&spec, 1, &dev),
                    spec.clone(),
                    tt,
                    &rl,
                    &dev,
                )
                .unwrap();
                let batch = learner.synthetic_batch(32, 1).unwrap();
                let path = if cached { "cached" } else { "full" };
                g.bench_function(BenchmarkId::new(tt.to_string(), path), |b| {
                    b.iter(|| learner.train_step(&batch).unwrap())
                });
            }
        }
        g.finish();
    }
}

fn bench_replay(c: &mut Criterion) {
    let mut g = c.benchmark_group("replay_84px");
    for cap in [60_000usize, 1_000_000] {
        // 1M frames at 84x84x3 would need 21 GB; the 1M case stores 8x8 frames to measure the
        // sum tree and bookkeeping at that size.
        let fb = if cap > 100_000 {
            3 * 8 * 8
        } else {
            3 * 84 * 84
        };
        let mut r = Replay::new(ReplayConfig {
            capacity: cap,
            frame_bytes: fb,
            feature_dim: 0,
            aux_dim: 0,
            streams: 1,
            alpha: 0.6,
            eps: 0.01,
        });
        let frame = vec![7u8; fb];
        // One step of a flight: the new frame, and the transition into it.
        let step = |r: &mut Replay, prev: FrameId| {
            let next = r.add_frame(&frame, None, None);
            r.push(Transition {
                state: prev,
                action: 1,
                reward: 0.5,
                next: Some(next),
            });
            next
        };
        let mut prev = r.add_frame(&frame, None, None);
        for _ in 0..cap {
            prev = step(&mut r, prev);
        }
        g.bench_function(BenchmarkId::new("push", cap), |b| {
            b.iter(|| prev = step(&mut r, prev))
        });
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let mut batch = Batch::default();
        g.bench_function(BenchmarkId::new("sample32", cap), |b| {
            b.iter(|| r.sample(32, 0.5, &mut rng, &mut batch))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(4));
    targets = bench_train_step, bench_replay
}
criterion_main!(benches);
