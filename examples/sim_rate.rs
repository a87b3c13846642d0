//! Env steps per second (physics + render + reward, random actions) of the paper preset's
//! simulator at a given size, drone count and renderer; `benches/vizdoom_peer.py` runs it
//! beside ViZDoom on the same pinned core.
//!
//! `cargo run --release --example sim_rate -- [SIZE] [DRONES] [RENDERER] [SECONDS] [WORLD]
//! [scaling]`, defaults 227 1 cpu 5 condo; WORLD may be an env file's path (its folder joins the
//! library). Prints one line: `env_steps_per_s=... load_s=... renderer=...`, load_s the library's
//! load with the world's meshes.
//!
//! With `scaling`, the same env steps in rounds of quarter-second slices: one on each core
//! alone (a rayon pool of one thread pinned to it), each followed by one on a pool of every
//! core, the steps running inside the pool. The line gives the medians over the rounds of the
//! single cores' mean rate, the pool's, and their ratio: the machine's speed drifts between
//! runs by more than the scaling measured, within a second far less, so slices taken side by
//! side compare like with like.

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
    let scaling = arg(5, "") == "scaling";
    let mut cfg = Config::load(
        "paper",
        &[
            format!("camera.renderer={renderer}"),
            format!("camera.width={size}"),
            format!("camera.height={size}"),
        ],
    )?;
    // WORLD may be an env file (a mesh world of `examples/mesh_worlds`): its folder is added.
    let world = match world.strip_suffix(".toml") {
        Some(stem) => {
            let file = std::path::Path::new(&world);
            cfg.library.env_dirs = vec![file.parent().unwrap_or(".".as_ref()).to_path_buf()];
            std::path::Path::new(stem)
                .file_name()
                .map_or(stem.to_string(), |n| n.to_string_lossy().into_owned())
        }
        None => world,
    };
    let load = Instant::now();
    let lib = Library::from_config(&cfg.library)?;
    let load_s = load.elapsed().as_secs_f64();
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
    if scaling {
        let cores = navrl::parallel::cores();
        let pinned = (0..cores)
            .map(|c| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .start_handler(move |_| pin(c))
                    .build()
            })
            .collect::<Result<Vec<_>, _>>()?;
        let all = rayon::ThreadPoolBuilder::new().num_threads(cores).build()?;
        // The steps run inside the pool (one hand-off a slice, not one a step: what is
        // measured is the env's step, not a caller waking for each).
        let mut rate = |pool: &rayon::ThreadPool, env: &mut navrl::env::SimEnv| {
            pool.install(|| -> anyhow::Result<f64> {
                let (slice, mut count) = (Instant::now(), 0);
                while slice.elapsed() < Duration::from_millis(250) {
                    step(env)?;
                    count += drones;
                }
                Ok(count as f64 / slice.elapsed().as_secs_f64())
            })
        };
        // Per round, one slice on each core alone, each followed by one on the whole pool,
        // and the round's ratio: the pool's mean rate to the single cores' mean. The host
        // slows one virtual core at a time, by up to half for seconds, so a single core's
        // figure stands for the machine only beside the others' taken at the same time.
        let mut rounds: Vec<[f64; 3]> = vec![];
        let t = Instant::now();
        while t.elapsed().as_secs_f64() < seconds {
            let (mut one, mut every) = (0.0, 0.0);
            for p in &pinned {
                one += rate(p, &mut env)? / cores as f64;
                every += rate(&all, &mut env)? / cores as f64;
            }
            rounds.push([one, every, every / one]);
        }
        let median = |i: usize| {
            let mut v: Vec<f64> = rounds.iter().map(|r| r[i]).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        println!(
            "one_core={:.0} cores_{cores}={:.0} ratio={:.2} rounds={} size={size} drones={drones} renderer={:?}",
            median(0),
            median(1),
            median(2),
            rounds.len(),
            env.renderer_name()
        );
        return Ok(());
    }
    let (mut steps, mut episodes) = (0usize, 0usize);
    let t = Instant::now();
    while t.elapsed().as_secs_f64() < seconds {
        episodes += step(&mut env)?;
        steps += drones;
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "env_steps_per_s={:.0} size={size} drones={drones} episodes={episodes} load_s={load_s:.3} renderer={:?}",
        steps as f64 / s,
        env.renderer_name()
    );
    Ok(())
}

/// Pins the calling thread to one core.
fn pin(core: usize) {
    // SAFETY: a zeroed cpu_set_t is an empty set; the calls only read the set given.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(core, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}
