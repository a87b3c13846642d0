//! What a run's weights files hold: the checkpoint header a config writes, and the network
//! loaded back under that config.

use std::path::Path;

use anyhow::Result;

use super::run_dir::policy_weights;
use crate::config::Config;
use crate::model::{self, AlexNetDuel, CheckpointHeader, NetSpec, TrainType};

pub fn load_model(cfg: &Config, path: &Path) -> Result<(AlexNetDuel, CheckpointHeader)> {
    let spec = cfg.net_spec()?;
    let device = model::device_of(&cfg.model)?;
    model::load(path, &spec, &device)
}

/// The weights that stand for a run (see [`policy_weights`]).
pub fn load_policy(cfg: &Config, run: &Path) -> Result<(AlexNetDuel, CheckpointHeader)> {
    load_model(cfg, &policy_weights(run))
}

pub fn header(cfg: &Config, spec: &NetSpec, tt: TrainType, step: u64) -> CheckpointHeader {
    CheckpointHeader {
        preset: cfg.preset.clone(),
        actions: spec.actions,
        train_type: tt,
        net: spec.clone(),
        step,
    }
}
