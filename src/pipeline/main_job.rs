//! `navrl pipeline`, the newcomer's main job: the paper's method on one test environment
//! from scratch to a comparison table.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use super::msf_table::{msf_line, msf_of, MSF_HEADER};
use super::names::{finetune_run, meta_run};
use super::train::{finetune_or_reuse, meta_phase, run_or_reuse};
use crate::config::Config;
use crate::durable;
use crate::model::TrainType;
use crate::sim::Library;

/// `navrl pipeline`: meta training, e2e and last2 fine-tuning on one test environment, then
/// Mean Safe Flight of random, meta-only, last2 and e2e, with the training time of each.
pub fn pipeline(cfg: &Config, out: &Path, env: &str, resume: bool) -> Result<String> {
    let variant = cfg.actions.variant;
    let lib = Library::from_config(&cfg.library)?;
    let meta = run_or_reuse(cfg, &meta_run(out), meta_phase(cfg, &lib, resume))?;
    let mut runs = vec![("meta".to_string(), meta)];
    for tt in [TrainType::E2e, TrainType::Last(2)] {
        runs.push((
            tt.to_string(),
            finetune_or_reuse(cfg, out, env, variant, tt, resume)?,
        ));
    }
    let starts = cfg.eval.starts;
    let mut table = String::new();
    writeln!(
        table,
        "# navrl pipeline: preset {}, test environment {env} ({variant} actions)\n",
        cfg.preset
    )?;
    writeln!(table, "{MSF_HEADER}")?;
    writeln!(
        table,
        "{}",
        msf_line("random", &msf_of(cfg, None, env, starts)?)
    )?;
    let run_dirs = [
        ("meta-only", meta_run(out)),
        ("last2", finetune_run(out, env, variant, TrainType::Last(2))),
        ("e2e", finetune_run(out, env, variant, TrainType::E2e)),
    ];
    for (name, d) in &run_dirs {
        writeln!(
            table,
            "{}",
            msf_line(name, &msf_of(cfg, Some(d), env, starts)?)
        )?;
    }
    writeln!(table, "\n| run | train type | steps | episodes | training time (s) | steps/s | stopped by | final return (moving avg) | policy |\n|---|---|---:|---:|---:|---:|---|---:|---|")?;
    for (name, s) in &runs {
        writeln!(
            table,
            "| {name} | {} | {} | {} | {:.0} | {:.1} | {} | {} | {} |",
            s.train_type,
            s.step,
            s.episodes,
            s.train_s,
            s.step as f64 / s.train_s.max(1e-9),
            s.stop_reason,
            s.final_return_ma.map_or("-".into(), |r| format!("{r:.2}")),
            s.policy_line()
        )?;
    }
    durable::write_file(out.join("summary.md"), &table).context("writing summary.md")?;
    Ok(table)
}
