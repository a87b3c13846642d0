//! navrl's acting forward at batch 1, layer by layer: the median milliseconds of each layer
//! over `rounds` frames, its share of the pass, its multiply-accumulates and the GFLOP/s they
//! ran at, so the slow ops and their distance from the machine's peak show. On the CPU
//! kernels a frame's convolutions run as one chain (`kernels::chain`) with each pool in its
//! convolution's epilogue: a pool's row then times laying that stage's output out for the
//! next convolution. The fc rows time burn's head, layer by layer; `q_values` (and
//! `act_cost`) run the same kernels from slices, the two streams side by side.
//! `cargo run --release --example act_ops -- PRESET [ROUNDS] [--threads N]` (the kernels on N
//! threads, default 1; pin it with `taskset` to compare with a peer).

use std::time::Instant;

use anyhow::{ensure, Context, Result};
use navrl::config::Config;
use navrl::model::{self, frames_to_tensor, AlexNetDuel};

fn main() -> Result<()> {
    model::keep_large_blocks();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args
        .first()
        .context("usage: act_ops PRESET [ROUNDS] [--threads N]")?;
    let rounds: usize = args.get(1).and_then(|r| r.parse().ok()).unwrap_or(30);
    let threads: usize = match args.iter().position(|a| a == "--threads") {
        Some(i) => args
            .get(i + 1)
            .and_then(|t| t.parse().ok())
            .context("--threads takes a number")?,
        None => 1,
    };
    let cfg = Config::load(preset, &[format!("model.threads={threads}")])?;
    let spec = cfg.net_spec()?;
    let device = model::device_of(&cfg.model)?;
    let net = AlexNetDuel::init(&spec, 5, &device);
    let [h, w] = spec.input;
    let frame: Vec<u8> = (0..h * w * 3).map(|i| (i * 31 % 251) as u8).collect();
    let mut names: Vec<String> = vec!["input (standardise)".into()];
    let mut macs = vec![0];
    for row in spec.layers() {
        names.push(row.name);
        macs.push(row.macs);
    }
    names.push("dueling sum, read back".into());
    macs.push(0);
    // samples[op][round], in milliseconds
    let mut samples = vec![vec![]; names.len()];
    for round in 0..rounds + 3 {
        let mut marks = vec![Instant::now()];
        let x = frames_to_tensor(&[&frame], w, h, &device);
        marks.push(Instant::now());
        let q = net.forward_observed(x, &mut || marks.push(Instant::now()));
        let q: Vec<f32> = q
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("Q-values as f32: {e:?}"))?;
        marks.push(Instant::now());
        ensure!(
            marks.len() == names.len() + 1 && q.len() == spec.actions,
            "{} marks for {} layers",
            marks.len() - 1,
            names.len()
        );
        // The first rounds warm the caches and the laid-out weights up.
        if round >= 3 {
            for (k, pair) in marks.windows(2).enumerate() {
                samples[k].push((pair[1] - pair[0]).as_secs_f64() * 1e3);
            }
        }
    }
    let medians: Vec<f64> = samples
        .iter_mut()
        .map(|s| {
            s.sort_by(f64::total_cmp);
            s[s.len() / 2]
        })
        .collect();
    let total: f64 = medians.iter().sum();
    println!("{preset} batch-1 forward by layer, {threads} thread(s), medians of {rounds} frames");
    println!("| layer | ms | share | MMACs | GFLOP/s |\n|---|---:|---:|---:|---:|");
    for ((name, ms), m) in names.iter().zip(&medians).zip(&macs) {
        let gflops = if *m > 0 {
            format!("{:.1}", 2.0 * *m as f64 / (ms * 1e-3) / 1e9)
        } else {
            "-".into()
        };
        println!(
            "| {name} | {ms:.3} | {:.1} % | {:.1} | {gflops} |",
            100.0 * ms / total,
            *m as f64 / 1e6
        );
    }
    println!("| sum of medians | {total:.3} | | | |");
    Ok(())
}
