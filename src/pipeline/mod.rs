//! The commands behind the CLI. Each takes plain arguments and returns a result, so tests can
//! call them without spawning the binary.

pub mod commands;
pub mod experiment;
pub mod interrupt;
pub mod model_info;
pub mod msf;
pub mod plot;
pub mod probe;
pub mod profile;
pub mod record;
pub mod report;
pub mod run_dir;
pub mod sim_tools;
pub mod training;
