//! navrl's acting forward at batch 1 (`model::q_values` on one frame, as the on-board loop and
//! every flight ask for it): milliseconds per frame, the median of `rounds` rounds.
//! `cargo run --release --example act_cost -- PRESET [ROUNDS] [--threads N] [--save CHECKPOINT]`
//! (the kernels on N threads, default 1; with `--save`, the seeded weights it timed, for
//! `benches/onnx_peer.py` to export).

use std::time::Instant;

use anyhow::{Context, Result};
use navrl::config::Config;
use navrl::model::{self, q_values, AlexNetDuel, TrainType};

fn main() -> Result<()> {
    model::keep_large_blocks();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args
        .first()
        .context("usage: act_cost PRESET [ROUNDS] [--threads N] [--save FILE]")?;
    let rounds: usize = args.get(1).and_then(|r| r.parse().ok()).unwrap_or(5);
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
    };
    let save = flag("--save");
    let threads: usize = match flag("--threads") {
        Some(t) => t.parse().context("--threads takes a number")?,
        None => 1,
    };
    let cfg = Config::load(preset, &[format!("model.threads={threads}")])?;
    let spec = cfg.net_spec()?;
    let device = model::device_of(&cfg.model)?;
    let net = AlexNetDuel::init(&spec, 5, &device);
    if let Some(p) = save {
        let h = navrl::store::header(&cfg, &spec, TrainType::E2e, 0);
        model::save(&net, &h, std::path::Path::new(p))?;
    }
    let [h, w] = spec.input;
    let frame: Vec<u8> = (0..h * w * 3).map(|i| (i * 31 % 251) as u8).collect();
    for _ in 0..3 {
        q_values(&net, &[&frame], w, h, &device)?;
    }
    let per_round = 20;
    let mut ms: Vec<f64> = (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..per_round {
                q_values(&net, &[&frame], w, h, &device)?;
            }
            Ok(t.elapsed().as_secs_f64() * 1e3 / per_round as f64)
        })
        .collect::<Result<_>>()?;
    ms.sort_by(f64::total_cmp);
    println!(
        "{preset} batch-1 forward on {threads} thread(s): {:.2} ms (median of {rounds} rounds of {per_round})",
        ms[rounds / 2]
    );
    Ok(())
}
