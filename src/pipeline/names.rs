//! Where runs live: every command names a fine-tune's directory here, so the pipeline, the
//! experiment and `finetune` agree on it (and on where lastK finds its e2e sibling).

use std::path::{Path, PathBuf};

use crate::config::Config;
use crate::env::ActionVariant;
use crate::model::TrainType;

/// Each seed's config and the folder its runs live in: `out` itself without `--seeds`.
pub fn seed_roots(cfg: &Config, out: &Path, seeds: &[u64]) -> Vec<(Config, PathBuf)> {
    if seeds.is_empty() {
        return vec![(cfg.clone(), out.to_path_buf())];
    }
    seeds
        .iter()
        .map(|&s| {
            let mut c = cfg.clone();
            c.seed = s;
            (c, out.join(format!("seed-{s}")))
        })
        .collect()
}

/// The meta run of an output folder.
pub fn meta_run(out: &Path) -> PathBuf {
    out.join("meta")
}

/// `<out>/<env>-<action space>-<train type>`.
pub fn finetune_run(out: &Path, env: &str, variant: ActionVariant, tt: TrainType) -> PathBuf {
    out.join(format!("{env}-{variant}-{tt}"))
}

/// The e2e run beside a fine-tune's directory, which sets its threshold.
pub fn e2e_sibling(run: &Path, env: &str, variant: ActionVariant) -> PathBuf {
    finetune_run(
        run.parent().unwrap_or(Path::new("")),
        env,
        variant,
        TrainType::E2e,
    )
}

/// Where `finetune --from-flights` writes by default: `runs/from-flights-<train type>`.
pub fn from_flights_run(tt: TrainType) -> PathBuf {
    PathBuf::from(format!("runs/from-flights-{tt}"))
}
