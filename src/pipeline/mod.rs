//! The commands behind the CLI. Each takes plain arguments and returns a result, so tests can
//! call them without spawning the binary.

pub mod sim_tools;
