//! Mean Safe Flight as the commands print it: a run's weights (or the random floor) flown
//! from the fixed starts, one Markdown row each.

use std::path::Path;

use anyhow::Result;

use crate::config::Config;
use crate::eval::{eval_msf, MsfResult, Policy};
use crate::sim::Library;
use crate::store::load_policy;

/// MSF of a run's weights (or the random floor, with `run = None`).
pub fn msf_of(cfg: &Config, run: Option<&Path>, env: &str, starts: usize) -> Result<MsfResult> {
    let lib = Library::from_config(&cfg.library)?;
    match run {
        None => eval_msf(cfg, &lib, env, &Policy::Random, starts),
        Some(r) => {
            let (model, _) = load_policy(cfg, r)?;
            eval_msf(cfg, &lib, env, &Policy::Greedy(&model), starts)
        }
    }
}

pub fn msf_line(name: &str, r: &MsfResult) -> String {
    let capped = r.capped.iter().filter(|c| **c).count();
    let per: Vec<String> = r.distances.iter().map(|d| format!("{d:.1}")).collect();
    format!(
        "| {name} | {:.1} | {:.1} | {capped}/{} | {} |",
        r.mean,
        r.std,
        r.distances.len(),
        per.join(" ")
    )
}

pub const MSF_HEADER: &str =
    "| policy | MSF (m) | std (m) | capped | per start (m) |\n|---|---:|---:|---:|---|";
