//! The commands behind the CLI. Each takes plain arguments and returns a result, so tests can
//! call them without spawning the binary.

pub mod experiment;
pub mod export;
pub mod job_graph;
pub mod main_job;
pub mod manifest;
pub mod model_info;
pub mod msf_table;
pub mod names;
pub mod profile;
pub mod report;
pub mod roofline;
pub mod sim_tools;
pub mod submit;
pub mod train;

pub use main_job::pipeline;
pub use msf_table::{msf_line, msf_of, MSF_HEADER};
pub use train::{
    e2e_threshold, finetune, finished_e2e, sibling_threshold, train_meta, FinetuneArgs,
};
