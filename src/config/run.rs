//! The sections of the run layers (`phase`, `eval`, `pipeline`): the offline phase
//! (`[meta]`), the online phase (`[finetune]`) and Mean Safe Flight (`[eval]`). They live
//! beside the aggregate because those layers take the whole config.

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MetaConfig {
    /// Meta environments to train on, visited in turn (empty = every meta environment of the
    /// library; the presets name the paper's eight).
    pub envs: Vec<String>,
    /// Environment steps of the offline phase.
    pub steps: u64,
    /// Switch to the next environment every this many steps (m of Algorithm 1).
    pub switch_every: u64,
    /// Drones flying at once in each environment (rendered in one batch).
    pub drones: usize,
    /// Write a checkpoint every this many steps (and at the end and on Ctrl-C).
    pub checkpoint_every: u64,
    /// Weight of the auxiliary depth loss: a linear head on the flattened convolutions
    /// predicts the depth map over the action grid beside the Q-loss (0: off, the paper).
    #[serde(default)]
    pub aux_depth: f32,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FinetuneConfig {
    /// Step budget of the online phase for lastK.
    pub steps: u64,
    /// Step budget of e2e, the run whose return sets lastK's threshold (the paper: 150,000
    /// against lastK's 300,000); absent (run directories written before the key): `steps`.
    #[serde(default)]
    pub e2e_steps: Option<u64>,
    /// Stop once the moving-average return over this many episodes reaches the e2e return.
    pub return_window: usize,
    /// Drones flying at once.
    pub drones: usize,
    pub checkpoint_every: u64,
    /// Exploration of the online phase, which starts from trained weights: random steps
    /// before training, and the step at which the greedy probability saturates.
    pub wait_before_train: u64,
    pub epsilon_saturation: u64,
    /// Greedy probability the online phase starts at (it acts on the meta policy at once).
    #[serde(default)]
    pub greedy_start: f32,
    /// lastK trains every this many steps (e2e keeps `rl.train_every`); absent: `rl.train_every`.
    #[serde(default)]
    pub lastk_train_every: Option<u64>,
    /// Every this many steps the weights fly greedily from `probe_starts` validation poses
    /// (never MSF starts), and the best of them are the run's policy; 0 or absent: the last
    /// step's weights, as in the paper.
    #[serde(default)]
    pub probe_every: u64,
    /// lastK stops only once its best probe also reaches e2e's best probe (both must probe).
    #[serde(default)]
    pub threshold_probe: bool,
    #[serde(default = "default_probe_starts")]
    pub probe_starts: usize,
    /// A probe flight stops here (it ranks weights; it does not measure how far they fly).
    #[serde(default = "default_probe_max_m")]
    pub probe_max_m: f32,
    /// At the end, the `confirm_top` best probed weights fly again from `confirm_starts` other
    /// validation poses, and the best of that flight is the run's policy: the maximum of many
    /// noisy probes overrates its winner. 0 or 1 (or absent): the best probe is the policy.
    #[serde(default)]
    pub confirm_top: usize,
    #[serde(default)]
    pub confirm_starts: usize,
}

fn default_probe_starts() -> usize {
    16
}

fn default_probe_max_m() -> f32 {
    30.0
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Start poses per environment for Mean Safe Flight (the listed ones, then seeded extras).
    pub starts: usize,
    /// A flight that reaches this distance is stopped and reported as capped.
    pub max_distance_m: f32,
}

/// What a run writes beside its JSON lines for people and tools to watch.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// A TensorBoard event file in each run directory, appended as the run goes.
    pub tensorboard: bool,
    /// The camera frame with its Q-values beside it, as a TensorBoard image, every this many
    /// episodes (0: none).
    pub image_every: u64,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig {
            tensorboard: true,
            image_every: 100,
        }
    }
}

impl MetaConfig {
    pub fn validate(&self) -> Result<()> {
        if !(self.aux_depth >= 0.0 && self.aux_depth.is_finite()) {
            bail!("meta.aux_depth must be 0 (off) or a positive weight");
        }
        Ok(())
    }
}

impl FinetuneConfig {
    pub fn validate(&self) -> Result<()> {
        if self.lastk_train_every == Some(0) {
            bail!("finetune.lastk_train_every must be positive");
        }
        if self.probe_every > 0 && (self.probe_starts == 0 || self.probe_max_m <= 0.0) {
            bail!("finetune.probe_starts and finetune.probe_max_m must be positive when probe_every is set");
        }
        if self.threshold_probe && self.probe_every == 0 {
            bail!("finetune.threshold_probe needs probes: set finetune.probe_every > 0");
        }
        if self.probe_every > 0 && self.confirm_top > 1 && self.confirm_starts == 0 {
            bail!("finetune.confirm_top needs poses to fly the candidates from: set finetune.confirm_starts > 0 (or confirm_top = 0)");
        }
        Ok(())
    }
}
