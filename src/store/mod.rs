//! Run storage: a run's directory and its files (config, weights, state, metrics), read and
//! written here only.

mod claim;
mod metrics;
mod run_dir;
mod state;
mod weights;

pub use claim::{claim_files, parse_generation, Claim};
pub use metrics::{moving_average, parse_lines, peak_moving_average, EpisodeLine, StepLine};
pub use run_dir::{parse_state, policy_weights, RunDir, BEST, POLICY, WEIGHTS};
pub use state::{Confirmed, PhaseKind, ProbeMark, RunState, RunStop};
pub use weights::{header, load_model, load_policy};
