//! The experiment matrix as stages of independent tasks, for engines that run array jobs
//! (Slurm job arrays, Kubernetes Indexed Jobs): `meta` (one per seed), `e2e` (per seed and
//! row, after its seed's meta), `lastk` (per seed, row and last4/3/2, after that row's e2e,
//! whose return is its threshold) and `report` (one, after all). A task claims its run
//! directory (`store::Claim`), so two tasks never train the same run, and resumes what a
//! killed one left.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};

use super::experiment::merge;
use super::manifest;
use super::names::{finetune_run, meta_run, seed_roots};
use super::train::{finetune_or_reuse, finished_run, meta_phase, run_or_reuse};
use crate::config::Config;
use crate::env::ActionVariant;
use crate::model::TrainType;
use crate::sim::Library;
use crate::store::Claim;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Meta,
    E2e,
    LastK,
    Report,
}

pub const STAGES: [Stage; 4] = [Stage::Meta, Stage::E2e, Stage::LastK, Stage::Report];
const LASTK: [TrainType; 3] = [TrainType::Last(4), TrainType::Last(3), TrainType::Last(2)];

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Meta => "meta",
            Stage::E2e => "e2e",
            Stage::LastK => "lastk",
            Stage::Report => "report",
        }
    }

    fn after(self) -> Option<Stage> {
        match self {
            Stage::Meta => None,
            Stage::E2e => Some(Stage::Meta),
            Stage::LastK => Some(Stage::E2e),
            Stage::Report => Some(Stage::LastK),
        }
    }
}

impl std::str::FromStr for Stage {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Stage> {
        STAGES
            .into_iter()
            .find(|st| st.name() == s)
            .with_context(|| format!("unknown stage {s:?} (meta, e2e, lastk or report)"))
    }
}

/// One task: which seed, row and train type it trains (the report has none).
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    pub seed: usize,
    pub row: usize,
    pub train_type: Option<TrainType>,
}

/// The tasks of a stage, in index order.
pub fn tasks(stage: Stage, seeds: usize, rows: usize) -> Vec<Task> {
    let task = |seed, row, train_type| Task {
        seed,
        row,
        train_type,
    };
    match stage {
        Stage::Meta => (0..seeds)
            .map(|s| task(s, 0, Some(TrainType::E2e)))
            .collect(),
        Stage::E2e => (0..seeds)
            .flat_map(|s| (0..rows).map(move |r| task(s, r, Some(TrainType::E2e))))
            .collect(),
        Stage::LastK => (0..seeds)
            .flat_map(|s| (0..rows).flat_map(move |r| LASTK.map(|tt| task(s, r, Some(tt)))))
            .collect(),
        Stage::Report => vec![task(0, 0, None)],
    }
}

/// The run directory a task trains.
fn task_run(
    stage: Stage,
    t: &Task,
    roots: &[(Config, PathBuf)],
    rows: &[(String, ActionVariant)],
) -> Option<PathBuf> {
    let dir = &roots[t.seed].1;
    let (env, v) = &rows[t.row];
    match (stage, t.train_type) {
        (Stage::Meta, _) => Some(meta_run(dir)),
        (Stage::Report, _) | (_, None) => None,
        (_, Some(tt)) => Some(finetune_run(dir, env, *v, tt)),
    }
}

/// `navrl experiment --plan`: each stage, its task count, what it waits for and what each
/// task runs.
pub fn describe(
    cfg: &Config,
    out: &Path,
    rows: &[(String, ActionVariant)],
    seeds: &[u64],
) -> String {
    let roots = seed_roots(cfg, out, seeds);
    let mut s = String::new();
    for stage in STAGES {
        let ts = tasks(stage, roots.len(), rows.len());
        let after = stage
            .after()
            .map_or("nothing".into(), |a| format!("every {} task", a.name()));
        let _ = writeln!(
            s,
            "stage {}: {} task{}, after {after}",
            stage.name(),
            ts.len(),
            if ts.len() == 1 { "" } else { "s" }
        );
        for (i, t) in ts.iter().enumerate() {
            let what = match task_run(stage, t, &roots, rows) {
                Some(run) => format!("trains {} (seed {})", run.display(), roots[t.seed].0.seed),
                None => format!("MSF of every run and the table in {}", out.display()),
            };
            let _ = writeln!(s, "  {}:{i}  {what}", stage.name());
        }
    }
    s
}

/// A task's index: given, else the engine's (`SLURM_ARRAY_TASK_ID`, `JOB_COMPLETION_INDEX`).
pub fn parse_task(spec: &str) -> Result<(Stage, usize)> {
    let (stage, index) = match spec.split_once(':') {
        Some((s, i)) => (
            s,
            Some(
                i.parse::<usize>()
                    .with_context(|| format!("task index in {spec:?}"))?,
            ),
        ),
        None => (spec, None),
    };
    let index = match index {
        Some(i) => i,
        None => ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
            .iter()
            .find_map(|k| std::env::var(k).ok())
            .with_context(|| format!("--task {spec}: no index given and neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set"))?
            .parse()
            .context("the task index from the environment")?,
    };
    Ok((stage.parse()?, index))
}

/// `navrl experiment --task STAGE[:I]`: runs one task under a claim on its run directory
/// (resuming a run a killed task left); the report checks every run is finished first
/// (`navrl report` merges a partial matrix).
pub fn run_task(
    cfg: &Config,
    out: &Path,
    rows: &[(String, ActionVariant)],
    seeds: &[u64],
    spec: &str,
    stale: Duration,
) -> Result<String> {
    let (stage, index) = parse_task(spec)?;
    manifest::write(cfg, out, rows, seeds)?;
    let roots = seed_roots(cfg, out, seeds);
    let ts = tasks(stage, roots.len(), rows.len());
    let Some(task) = ts.get(index) else {
        bail!(
            "stage {} has {} tasks; index {index} is out of range",
            stage.name(),
            ts.len()
        )
    };
    if stage == Stage::Report {
        let missing: Vec<String> = [Stage::Meta, Stage::E2e, Stage::LastK]
            .into_iter()
            .flat_map(|st| {
                tasks(st, roots.len(), rows.len())
                    .into_iter()
                    .map(move |t| (st, t))
            })
            .filter_map(|(st, t)| task_run(st, &t, &roots, rows))
            .filter(|r| finished_run(r).is_none())
            .map(|r| r.display().to_string())
            .collect();
        if !missing.is_empty() {
            bail!("not finished yet: {}", missing.join(", "));
        }
        return Ok(merge(cfg, out, rows, seeds)?.markdown);
    }
    let (c, dir) = &roots[task.seed];
    let run = task_run(stage, task, &roots, rows).context("a training task has a run")?;
    // What it waits for must be there: a meta run for e2e, the e2e run (lastK's threshold).
    let needs = match stage {
        Stage::E2e => Some(meta_run(dir)),
        Stage::LastK => Some(finetune_run(
            dir,
            &rows[task.row].0,
            rows[task.row].1,
            TrainType::E2e,
        )),
        _ => None,
    };
    if let Some(n) = needs.filter(|n| finished_run(n).is_none()) {
        bail!("{} is not finished: run its stage first", n.display());
    }
    let claim = Claim::acquire(&run, stale, Duration::from_secs(2))?;
    let state = if stage == Stage::Meta {
        let lib = Library::from_config(&c.library)?;
        run_or_reuse(c, &run, meta_phase(c, &lib, true))?
    } else {
        let mut c = c.clone();
        let (env, v) = &rows[task.row];
        c.actions.variant = *v;
        let tt = task
            .train_type
            .context("a training task has a train type")?;
        finetune_or_reuse(&c, dir, env, *v, tt, true)?
    };
    claim
        .release()
        .with_context(|| format!("{} may have been trained twice", run.display()))?;
    Ok(format!(
        "{spec}: {} finished at step {} ({})",
        run.display(),
        state.step,
        state.stop_reason
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_graph_has_a_task_per_seed_row_and_train_type() {
        let counts: Vec<usize> = STAGES.iter().map(|&s| tasks(s, 2, 5).len()).collect();
        assert_eq!(counts, vec![2, 10, 30, 1]);
        let lastk = tasks(Stage::LastK, 2, 5);
        assert_eq!(
            lastk[0],
            Task {
                seed: 0,
                row: 0,
                train_type: Some(TrainType::Last(4))
            }
        );
        assert_eq!(
            lastk[29],
            Task {
                seed: 1,
                row: 4,
                train_type: Some(TrainType::Last(2))
            }
        );
        let cfg = Config::load("tiny", &[]).unwrap();
        let rows = vec![("condo".to_string(), ActionVariant::Rotated)];
        let plan = describe(&cfg, Path::new("x"), &rows, &[3, 4]);
        assert!(
            plan.contains("stage lastk: 6 tasks, after every e2e task"),
            "{plan}"
        );
        assert!(
            plan.contains("lastk:5  trains x/seed-4/condo-rotated-last2 (seed 4)"),
            "{plan}"
        );
        assert!(
            plan.contains("stage report: 1 task, after every lastk task"),
            "{plan}"
        );
    }

    #[test]
    fn a_task_names_its_index_or_takes_the_engines() {
        assert_eq!(parse_task("e2e:3").unwrap(), (Stage::E2e, 3));
        assert!(parse_task("train:0").is_err());
        assert!(parse_task("meta:x").is_err());
    }
}
