//! Mean Safe Flight: from the same fixed start poses for every policy, fly greedily until the
//! first crash; the distance flown (capped at a maximum) per start, then mean and spread.

use anyhow::Result;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::starts::msf_starts_in;
use crate::config::Config;
use crate::env::{Environment, SimEnv, SimEnvBuilder};
use crate::model::{q_values, AlexNetDuel};
use crate::rl::argmax;
use crate::sim::{DronePose, Library};

pub enum Policy<'a> {
    /// Uniformly random actions (the floor).
    Random,
    Greedy(&'a AlexNetDuel),
}

#[derive(Debug, Clone, PartialEq)]
pub struct MsfResult {
    pub distances: Vec<f32>,
    pub capped: Vec<bool>,
    pub mean: f32,
    pub std: f32,
}

impl MsfResult {
    /// Mean and (population) standard deviation of safe flights, one per start or episode.
    pub fn from(distances: Vec<f32>, capped: Vec<bool>) -> Self {
        let n = distances.len().max(1) as f32;
        let mean = distances.iter().sum::<f32>() / n;
        let std = (distances
            .iter()
            .map(|d| (d - mean) * (d - mean))
            .sum::<f32>()
            / n)
            .sqrt();
        MsfResult {
            distances,
            capped,
            mean,
            std,
        }
    }
}

/// Flies `policy` from every start at once (one drone per start, rendered in one batch).
pub fn eval_msf(
    cfg: &Config,
    lib: &Library,
    env_name: &str,
    policy: &Policy,
    n_starts: usize,
) -> Result<MsfResult> {
    let mut env = SimEnvBuilder::new(cfg, lib, &[env_name])?
        .agents(n_starts)
        .build()?;
    let starts = msf_starts_in(&mut env, cfg, env_name, n_starts)?;
    fly_from(&mut env, cfg, &starts, policy, cfg.eval.max_distance_m)
}

/// Flies `policy` in the current world of `env` (one drone per start) until every drone has
/// crashed or covered `max` metres (then it counts as capped).
pub fn fly_from(
    env: &mut SimEnv,
    cfg: &Config,
    starts: &[DronePose],
    policy: &Policy,
    max: f32,
) -> Result<MsfResult> {
    let k = starts.len();
    env.place_drones(starts)?;
    let (w, h) = env.frame_size();
    let device = crate::model::device_of(&cfg.model)?;
    let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0x5AFE);
    let mut distance = vec![0.0f32; k];
    let mut done = vec![false; k];
    let mut capped = vec![false; k];
    let n_actions = env.num_actions();
    // Turning-only actions (Tello) cover no distance: bound the steps as well.
    let min_step = cfg
        .actions
        .step_m
        .min(cfg.actions.tello_forward_m)
        .max(0.05);
    let max_steps = (8.0 * max / min_step) as usize + 10;
    for _ in 0..max_steps {
        if done.iter().all(|d| *d) {
            break;
        }
        // Only drones still flying are stepped (and ask the network): a landed drone's
        // result is in, and no drone's step depends on another's.
        let mut actions: Vec<Option<usize>> = vec![None; k];
        match policy {
            // One draw per drone, landed or not, so each drone's draws are those of its start.
            Policy::Random => {
                for (i, a) in actions.iter_mut().enumerate() {
                    let draw = rng.random_range(0..n_actions);
                    *a = (!done[i]).then_some(draw);
                }
            }
            Policy::Greedy(model) => {
                let flying: Vec<usize> = (0..k).filter(|&i| !done[i]).collect();
                let frames: Vec<&[u8]> = flying.iter().map(|&i| env.observation(i)).collect();
                let q = q_values(model, &frames, w as usize, h as usize, &device)?;
                for (j, &i) in flying.iter().enumerate() {
                    actions[i] = Some(argmax(&q[j * n_actions..(j + 1) * n_actions]));
                }
            }
        }
        let steps = env.step_some(&actions)?;
        for (i, s) in steps.iter().enumerate() {
            let Some(s) = s else { continue };
            distance[i] = s.episode_m.min(max);
            if s.done {
                done[i] = true;
            } else if s.episode_m >= max {
                done[i] = true;
                capped[i] = true;
            }
        }
    }
    Ok(MsfResult::from(distance, capped))
}
