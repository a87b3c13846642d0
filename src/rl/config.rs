//! The `[rl]` section: Double DQN with prioritized replay, as the learner and trainer run it.

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

use crate::model::TrainType;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RlConfig {
    /// "e2e" or "lastK" (K = 1..5): which layers train.
    pub train_type: TrainType,
    /// lastK: cache the frozen trunk's output with each frame and train only the head.
    pub cache_frozen: bool,
    pub gamma: f32,
    pub lr: f64,
    pub adam_beta1: f32,
    pub adam_beta2: f32,
    pub batch: usize,
    /// Replay capacity in transitions.
    pub buffer: usize,
    pub train_every: u64,
    /// Train in the background while the drones fly: each step trains on a batch sampled at
    /// its turn and its weights take over at the next one (acting lags one update). The
    /// ratio of environment steps to training steps is unchanged, and a seed still fixes
    /// the run.
    #[serde(default)]
    pub overlap: bool,
    /// Steps of purely random flight before training starts.
    pub wait_before_train: u64,
    /// The target network is copied from the online one every this many steps.
    pub target_every: u64,
    /// "exponential" (the original's) or "linear".
    pub epsilon_schedule: EpsilonKind,
    /// Step at which the exponential schedule saturates (or the linear one ends).
    pub epsilon_saturation: u64,
    /// Highest probability of the greedy action.
    pub greedy_max: f32,
    /// Greedy probability at the start of the schedule (also before `wait_before_train`);
    /// 0 is the original: purely random flight first.
    #[serde(default)]
    pub greedy_start: f32,
    pub per_alpha: f32,
    /// Importance-sampling exponent at the start; annealed linearly to 1 over `per_beta_steps`.
    pub per_beta0: f32,
    pub per_beta_steps: u64,
    pub per_eps: f32,
    /// Clip the TD error to [-td_clip, td_clip] before the Huber loss (0 = no clipping).
    pub td_clip: f32,
    pub huber_delta: f32,
    /// "mean" or "sum" of the weighted per-sample losses ("sum" as in the original).
    pub reduction: Reduction,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum EpsilonKind {
    Exponential,
    Linear,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Reduction {
    Mean,
    Sum,
}

impl RlConfig {
    pub fn validate(&self) -> Result<()> {
        if self.batch == 0
            || self.buffer < self.batch
            || self.train_every == 0
            || self.target_every == 0
        {
            bail!("rl.batch, rl.train_every and rl.target_every must be positive and rl.buffer >= rl.batch");
        }
        Ok(())
    }
}
