//! Where flights begin: MSF's fixed start poses, the training pool beside them, and the two
//! validation sets of model selection, each drawn with a seed of its own and never an MSF start.

use anyhow::{Context, Result};

use crate::config::Config;
use crate::env::{SimEnv, SimEnvBuilder, TooFewStarts};
use crate::sim::{DronePose, Library};

/// The evaluation start poses of an environment: its listed starts, then safe poses in free
/// cells drawn from a seed derived from the config seed and the environment's name (the same
/// for every policy and train type).
pub fn msf_starts(cfg: &Config, lib: &Library, env_name: &str, n: usize) -> Result<Vec<DronePose>> {
    let mut env = SimEnvBuilder::new(cfg, lib, &[env_name])?.build()?;
    msf_starts_in(&mut env, cfg, env_name, n)
}

/// [`msf_starts`] in the current world of an environment already built.
pub fn msf_starts_in(
    env: &mut SimEnv,
    cfg: &Config,
    env_name: &str,
    n: usize,
) -> Result<Vec<DronePose>> {
    let mut starts: Vec<DronePose> = env.starts().iter().copied().take(n).collect();
    let extra = sample(
        env,
        cfg,
        n - starts.len(),
        cfg.seed ^ name_hash(env_name),
        &[],
    )
    .with_context(|| format!("{n} MSF start poses in {env_name}"))?;
    starts.extend(extra);
    Ok(starts)
}

/// Adds `drone.train_starts` poses to the reset pool of every world of a training environment
/// (`names` in world order): drawn with their own seed, never one of the world's MSF starts, so
/// training episodes begin all over the plan and MSF flies from poses none of them began at
/// (beyond the listed starts, which both use).
pub fn add_training_starts(env: &mut SimEnv, cfg: &Config, names: &[&str]) -> Result<()> {
    let n = cfg.drone.train_starts;
    if n == 0 {
        return Ok(());
    }
    let current = env.current_world();
    for (w, name) in names.iter().enumerate() {
        env.switch_world(w)?;
        let pool = poses_beside_msf(env, cfg, name, n, TRAIN_SALT)
            .with_context(|| format!("drone.train_starts = {n} in {name}"))?;
        env.add_starts(&pool);
    }
    env.switch_world(current)
}

const TRAIN_SALT: u64 = 0x7124_1A57_0000_0000;
const PROBE_SALT: u64 = 0x960B_E000_0000_0000;
const CONFIRM_SALT: u64 = 0xC0F1_3000_0000_0000;

/// `n` safe poses in the current world, drawn with a seed of their own (`salt`), none of them
/// one of the world's `eval.starts` MSF starts.
fn poses_beside_msf(
    env: &mut SimEnv,
    cfg: &Config,
    name: &str,
    n: usize,
    salt: u64,
) -> Result<Vec<DronePose>> {
    let held_out = msf_starts_in(env, cfg, name, cfg.eval.starts)?;
    sample(env, cfg, n, cfg.seed ^ name_hash(name) ^ salt, &held_out)
}

/// [`SimEnv::sample_free_poses`]; where it fails in a world with meshes, the error says which
/// keys to change. An imported scene is often open (a courtyard, a scan without a ceiling) or
/// not at the height navrl flies, and neither shows in the cause alone.
fn sample(
    env: &mut SimEnv,
    cfg: &Config,
    n: usize,
    seed: u64,
    exclude: &[DronePose],
) -> Result<Vec<DronePose>> {
    let meshes = !env.world().triangles.is_empty();
    let name = env.world().name.clone();
    env.sample_free_poses(n, seed, exclude).map_err(|e| {
        if meshes && e.downcast_ref::<TooFewStarts>().is_some() {
            e.context(open_scene_advice(&name, cfg.drone.altitude_m))
        } else {
            e
        }
    })
}

/// What to try when no start pose can be drawn in the mesh world `name`; it names the keys
/// exactly as its env file and the config spell them.
fn open_scene_advice(name: &str, altitude_m: f32) -> String {
    format!(
        "too few start poses could be drawn in {name}, a world with meshes. They are drawn at \
         drone.altitude_m = {altitude_m} m, each in a free cell that the env file's `inside` \
         keeps; under inside = \"rays\" (the default with [[mesh]]) a cell counts only where \
         rays up, down and level all around meet the scene's front faces, which no cell of an \
         open scene (a courtyard, a scan without a ceiling) does. In {name}'s env file, try \
         inside = \"map\" (every free cell of the meshes' extent; the drone is out of bounds \
         above height_m), with start_region = {{ min = [x, y], max = [x, y] }} to draw only \
         over the part meant for flying; and check that drone.altitude_m lies between the \
         scene's floor and ceiling: move its floor to z = 0 with [[mesh]] offset = [x, y, z], \
         or set drone.altitude_m in the config (--set drone.altitude_m=...)"
    )
}

/// The validation poses a fine-tune's probe flies from (`finetune.probe_starts`): drawn like
/// the training pool but with another seed, and never an MSF start, so choosing weights by
/// them does not look at the test.
pub fn probe_starts_in(env: &mut SimEnv, cfg: &Config, name: &str) -> Result<Vec<DronePose>> {
    let n = cfg.finetune.probe_starts;
    poses_beside_msf(env, cfg, name, n, PROBE_SALT)
        .with_context(|| format!("finetune.probe_starts = {n} in {name}"))
}

/// The second validation set, which the best probes fly again from (`finetune.confirm_starts`).
pub fn confirm_starts_in(env: &mut SimEnv, cfg: &Config, name: &str) -> Result<Vec<DronePose>> {
    let n = cfg.finetune.confirm_starts;
    poses_beside_msf(env, cfg, name, n, CONFIRM_SALT)
        .with_context(|| format!("finetune.confirm_starts = {n} in {name}"))
}

fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}
