//! Evaluation in the simulator: Mean Safe Flight from fixed start poses, and the probes that
//! select a run's weights from validation poses (never an MSF start).

mod msf;
mod probe;
mod starts;
pub mod stats;

pub use msf::{eval_msf, fly_from, MsfResult, Policy};
pub use probe::Probe;
pub use starts::{
    add_training_starts, confirm_starts_in, msf_starts, msf_starts_in, probe_starts_in,
};
