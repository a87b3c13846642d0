//! navrl's acting forward at batch 1 (`model::q_values` on one frame, as the on-board loop and
//! every flight ask for it): milliseconds per frame, the median of `rounds` rounds, and the
//! cores those rounds kept busy (the process's CPU time over the wall time, from
//! `/proc/self/stat` where there is one).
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
    let (cpu0, wall0) = (cpu_seconds(), Instant::now());
    let mut ms: Vec<f64> = (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..per_round {
                q_values(&net, &[&frame], w, h, &device)?;
            }
            Ok(t.elapsed().as_secs_f64() * 1e3 / per_round as f64)
        })
        .collect::<Result<_>>()?;
    let busy = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => format!(
            ", {:.2} cores busy",
            (b - a) / wall0.elapsed().as_secs_f64()
        ),
        _ => String::new(),
    };
    ms.sort_by(f64::total_cmp);
    println!(
        "{preset} batch-1 forward on {threads} thread(s): {:.3} ms (median of {rounds} rounds of {per_round}){busy}",
        ms[rounds / 2]
    );
    Ok(())
}

/// User and system CPU seconds of the whole process (every thread) so far, from Linux's
/// `/proc/self/stat` (fields 14 and 15, in clock ticks of 1/100 s); None elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) may hold spaces; the fields after it are plain.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
