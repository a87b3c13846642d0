//! How far a one-step-lookahead oracle flies in an environment: at every step it tries each
//! action from the drone's pose in a second simulator (with its own noise draw) and takes the
//! one with the best reward. It is a check on the environment and reward calibration — a
//! learnt reactive policy has room to improve when this flies far and random flight does not.
//! `cargo run --release --example lookahead -- condo [key=value ...]`

use navrl::config::Config;
use navrl::env::{Environment, SimEnvBuilder};
use navrl::eval::msf_starts;
use navrl::sim::Library;

fn main() -> anyhow::Result<()> {
    let env_name = std::env::args().nth(1).unwrap_or_else(|| "condo".into());
    let overrides: Vec<String> = std::env::args().skip(2).collect();
    let cfg = Config::load("cpu", &overrides)?;
    let lib = Library::from_config(&cfg.library)?;
    let starts = msf_starts(&cfg, &lib, &env_name, cfg.eval.starts)?;
    let mut flyer = SimEnvBuilder::new(&cfg, &lib, &[&env_name])?.build()?;
    let n = flyer.num_actions();
    let mut probe = SimEnvBuilder::new(&cfg, &lib, &[&env_name])?
        .agents(n)
        .agent_base(1)
        .build()?;
    let all: Vec<usize> = (0..n).collect();
    let max = cfg.eval.max_distance_m;
    let mut flown = Vec::with_capacity(starts.len());
    for start in &starts {
        flyer.place_drone(0, *start)?;
        let mut dist = 0.0;
        while dist < max {
            probe.place_drones(&vec![flyer.poses()[0]; n])?;
            let tried = probe.step(&all)?;
            let best = (0..n)
                .max_by(|&a, &b| {
                    let r = |i: usize| if tried[i].done { -1.0 } else { tried[i].reward };
                    r(a).total_cmp(&r(b))
                })
                .unwrap_or(0);
            let s = flyer.step(&[best])?[0];
            dist = s.episode_m.min(max);
            if s.done {
                break;
            }
        }
        flown.push(dist);
    }
    let mean = flown.iter().sum::<f32>() / flown.len().max(1) as f32;
    let list: Vec<String> = flown.iter().map(|d| format!("{d:.1}")).collect();
    println!(
        "{env_name}: lookahead MSF {mean:.1} m over {} starts ({})",
        flown.len(),
        list.join(" ")
    );
    Ok(())
}
