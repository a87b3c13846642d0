//! A fixed drive of navrl's `SimEnv` through its Rust API, printed as one JSON line per step:
//! what the Python package's `VectorEnv(autoreset="same_step")` must give for the same
//! environment, config and actions (python/tests/test_determinism.py compares them).
//! `cargo run --example sim_trace -- ENV PRESET DRONES STEPS [KEY=VALUE ...]`; drone i's
//! action at step t is `(7 t + 3 i) mod actions`. Frames are summarised by checksums.

use anyhow::{Context, Result};
use navrl::config::Config;
use navrl::env::{Environment, SimEnvBuilder};
use navrl::sim::Library;

/// Sum of `value_j * (j + 1)` over a frame, wrapping: what numpy computes in uint64.
fn checksum(values: impl Iterator<Item = u64>) -> u64 {
    values.enumerate().fold(0u64, |s, (j, v)| {
        s.wrapping_add(v.wrapping_mul(j as u64 + 1))
    })
}

fn rgb_sum(rgb: &[u8]) -> String {
    checksum(rgb.iter().map(|&b| b as u64)).to_string()
}

fn depth_sum(depth: &[f32]) -> String {
    checksum(depth.iter().map(|d| d.to_bits() as u64)).to_string()
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: sim_trace ENV PRESET DRONES STEPS [KEY=VALUE ...]";
    let [env, preset, drones, steps] = [0, 1, 2, 3].map(|i| args.get(i).cloned());
    let (env, preset) = (env.context(usage)?, preset.context(usage)?);
    let drones: usize = drones.context(usage)?.parse().context(usage)?;
    let steps: usize = steps.context(usage)?.parse().context(usage)?;
    let cfg = Config::load(&preset, &args[4..])?;
    let lib = Library::from_config(&cfg.library)?;
    let mut sim = SimEnvBuilder::new(&cfg, &lib, &[env.as_str()])?
        .agents(drones)
        .keep_final(true)
        .build()?;
    let n = sim.num_actions();
    let mut depth = vec![];
    let mut sums = |sim: &navrl::env::SimEnv| -> (Vec<String>, Vec<String>) {
        (0..drones)
            .map(|i| {
                sim.depth_into(i, &mut depth);
                (rgb_sum(sim.observation(i)), depth_sum(&depth))
            })
            .unzip()
    };
    let (rgb, dep) = sums(&sim);
    println!("{}", serde_json::json!({ "rgb": rgb, "depth": dep }));
    for t in 0..steps {
        let actions: Vec<usize> = (0..drones).map(|i| (7 * t + 3 * i) % n).collect();
        let out = sim.step(&actions)?;
        let (rgb, dep) = sums(&sim);
        let finals: Vec<Option<[String; 2]>> = (0..drones)
            .map(|i| {
                sim.final_view(i)
                    .map(|v| [rgb_sum(&v.observation), depth_sum(&v.depth)])
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "rgb": rgb,
                "depth": dep,
                "reward": out.iter().map(|s| s.reward).collect::<Vec<_>>(),
                "done": out.iter().map(|s| s.done).collect::<Vec<_>>(),
                "crash": out.iter().map(|s| s.crash.map_or("", |c| c.name())).collect::<Vec<_>>(),
                "distance_m": out.iter().map(|s| s.episode_m).collect::<Vec<_>>(),
                "final": finals,
            })
        );
    }
    Ok(())
}
