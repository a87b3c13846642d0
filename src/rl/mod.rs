//! Reinforcement learning: prioritized replay over a frame store, the Double-DQN learner,
//! exploration schedules and the training loop over the `env::Environment` trait.
//!
//! With `rl.overlap` a training step starts at its turn (every `train_every` env steps) on a
//! batch sampled then and is finished at the next turn, at a target sync, or before an
//! evaluation or save; acting in between uses the weights one update behind, and a finished
//! step's priorities skip replay slots rewritten meanwhile. When a step finishes depends on
//! the turn, never on the scheduler, so a seed still fixes the run. With `rl.cache_frozen`
//! the forward pass that acts also stores the frozen trunk's output with the frame, and a
//! lastK step runs only the head. Frozen parameters are `no_grad`: no gradient, no Adam state.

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
pub use ddqn::{Evaluation, Learner, TrainStats};
pub use replay::{Batch, FrameId, Replay, ReplayConfig, Transition};
pub use schedule::{argmax, greedy_probability, per_beta};
pub use sum_tree::SumTree;
pub use trainer::{EpisodeRecord, StepReport, Trainer};
