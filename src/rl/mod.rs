//! Reinforcement learning: prioritized replay over a frame store, the Double-DQN learner,
//! exploration schedules and the training loop over the `env::Environment` trait.

mod adam;
mod aux_depth;
mod config;
mod ddqn;
#[cfg(feature = "flex")]
mod head_step;
mod learner_thread;
mod replay;
mod schedule;
mod step;
mod sum_tree;
mod trainer;

pub use adam::FusedAdam;
pub use config::{EpsilonKind, Reduction, RlConfig};
pub use ddqn::{argmax, Evaluation, Learner, TrainStats};
pub use replay::{Batch, FrameId, Replay, ReplayConfig, Transition};
pub use schedule::{greedy_probability, per_beta};
pub use sum_tree::SumTree;
pub use trainer::{EpisodeRecord, StepReport, Trainer};
