//! Run storage: a run's directory and its files (config, weights, state, metrics), read and
//! written here only.

mod claim;
mod metrics;
mod run_dir;
mod state;
mod weights;

pub use claim::Claim;
pub use metrics::{moving_average, peak_moving_average, EpisodeLine, StepLine};
pub use run_dir::{policy_weights, RunDir, BEST, POLICY, WEIGHTS};
pub use state::{Confirmed, PhaseKind, ProbeMark, RunState, RunStop};
pub use weights::{header, load_model, load_policy};
