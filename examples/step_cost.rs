//! Prints what one training step costs, piece by piece, for a preset:
//! `cargo run --release --example step_cost -- cpu [key=value ...]`.

use std::time::Instant;

use navrl::config::Config;
use navrl::model::{device_of, AlexNetDuel, TrainType};
use navrl::rl::{Batch, Learner};

fn main() -> anyhow::Result<()> {
    navrl::model::keep_large_blocks();
    let preset = std::env::args().nth(1).unwrap_or_else(|| "cpu".into());
    let overrides: Vec<String> = std::env::args().skip(2).collect();
    let cfg = Config::load(&preset, &overrides)?;
    let spec = cfg.net_spec()?;
    let dev = device_of(&cfg.model)?;
    let fb = 3 * spec.input[0] * spec.input[1];
    // `STEP_COST_ONLY=last2` times that train type alone.
    let only = std::env::var("STEP_COST_ONLY").unwrap_or_default();
    let types = [TrainType::E2e, TrainType::Last(2)];
    for tt in types.into_iter().filter(|t| t.to_string().contains(&only)) {
        let learner0 = Learner::new(
            AlexNetDuel::init(&spec, 1, &dev),
            spec.clone(),
            tt,
            &cfg.rl,
            &dev,
        )?;
        let frames: Vec<u8> = (0..32 * fb).map(|i| (i * 7 % 251) as u8).collect();
        let refs: Vec<&[u8]> = frames.chunks(fb).collect();
        let ev = learner0.evaluate(&refs)?;
        let mut b = Batch {
            states: frames.clone(),
            next_states: frames.clone(),
            features: ev.features.clone(),
            next_features: ev.features,
            ..Default::default()
        };
        b.slots = (0..32).collect();
        b.weights = vec![1.0; 32];
        b.actions = vec![3; 32];
        b.rewards = vec![0.5; 32];
        b.not_done = vec![1.0; 32];
        let mut learner = learner0;
        let time = |label: &str, n: u32, f: &mut dyn FnMut()| {
            f();
            let t = Instant::now();
            for _ in 0..n {
                f();
            }
            println!(
                "{tt:>5} {label:<22} {:>8.2} ms",
                t.elapsed().as_secs_f64() * 1e3 / n as f64
            );
        };
        time("evaluate 1 frame", 20, &mut || {
            learner.evaluate(&refs[..1]).unwrap();
        });
        time("targets (2 fwd x32)", 10, &mut || {
            learner.targets(&b).unwrap();
        });
        time("train_step (32)", 10, &mut || {
            learner.train_step(&b).unwrap();
        });
    }
    Ok(())
}
