//! Env steps per second (physics + render + reward, random actions) of the paper preset's
//! simulator at a given size, drone count and renderer; `benches/vizdoom_peer.py` runs it
//! beside ViZDoom on the same pinned core.
//!
//! `cargo run --release --example sim_rate -- [SIZE] [DRONES] [RENDERER] [SECONDS] [WORLD]`,
//! defaults 227 1 cpu 5 condo. Prints one line: `env_steps_per_s=... renderer=...`.

use std::time::{Duration, Instant};

use anyhow::Context;
use navrl::config::Config;
use navrl::env::{Environment, SimEnvBuilder};
use navrl::sim::Library;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: &str| args.get(i).cloned().unwrap_or_else(|| default.into());
    let size: u32 = arg(0, "227").parse().context("SIZE")?;
    let drones: usize = arg(1, "1").parse().context("DRONES")?;
    let renderer = arg(2, "cpu");
    let seconds: f64 = arg(3, "5").parse().context("SECONDS")?;
    let world = arg(4, "condo");
    let cfg = Config::load(
        "paper",
        &[
            format!("camera.renderer={renderer}"),
            format!("camera.width={size}"),
            format!("camera.height={size}"),
        ],
    )?;
    let lib = Library::load(&cfg.library.env_dirs)?;
    let mut env = SimEnvBuilder::new(&cfg, &lib, &[world.as_str()])?
        .agents(drones)
        .build()?;
    let n = env.num_actions();
    // A fixed LCG: the same action sequence for every renderer and run.
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let mut actions = vec![0; drones];
    let mut step = |env: &mut dyn Environment| -> anyhow::Result<usize> {
        for a in actions.iter_mut() {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            *a = (x >> 33) as usize % n;
        }
        Ok(env.step(&actions)?.iter().filter(|s| s.done).count())
    };
    let warm = Instant::now();
    while warm.elapsed() < Duration::from_millis(300) {
        step(&mut env)?;
    }
    let (mut steps, mut episodes) = (0usize, 0usize);
    let t = Instant::now();
    while t.elapsed().as_secs_f64() < seconds {
        episodes += step(&mut env)?;
        steps += drones;
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "env_steps_per_s={:.0} size={size} drones={drones} episodes={episodes} renderer={:?}",
        steps as f64 / s,
        env.renderer_name()
    );
    Ok(())
}
