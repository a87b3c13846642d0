//! The policy a Tello flies: a 3-action network under the config with the Tello's moves, and
//! the online phase's exploration for learning in flight or from recorded flights.

use std::path::Path;

use anyhow::{bail, Result};

use crate::config::Config;
use crate::env::ActionKind;
use crate::model::{self, NetSpec, TrainType};
use crate::rl::{Learner, RlConfig};

/// What flying (or fine-tuning from flights) a 3-action policy needs: the config with the
/// Tello's moves, the network's spec, the online phase's RL settings, and the learner over
/// `checkpoint`'s weights.
pub struct TelloPolicy {
    pub cfg: Config,
    pub spec: NetSpec,
    pub rl: RlConfig,
    pub learner: Learner,
}

impl TelloPolicy {
    pub fn load(cfg: &Config, checkpoint: &Path, tt: TrainType) -> Result<TelloPolicy> {
        // The drone has the Tello's three moves whatever the preset's simulator actions are.
        let mut cfg = cfg.clone();
        cfg.actions.kind = ActionKind::Tello;
        let header = model::read_header(checkpoint)?;
        if header.actions != 3 {
            bail!(
                "{} has {} actions; the Tello flies the 3-action network (train it with --set actions.kind=tello)",
                checkpoint.display(),
                header.actions
            );
        }
        let spec = cfg.net_spec()?;
        let device = model::device_of(&cfg.model)?;
        let (net, _) = model::load(checkpoint, &spec, &device)?;
        let mut rl = cfg.rl.clone();
        rl.wait_before_train = cfg.finetune.wait_before_train;
        rl.epsilon_saturation = cfg.finetune.epsilon_saturation;
        let learner = Learner::new(net, spec.clone(), tt, &rl, &device)?;
        Ok(TelloPolicy {
            cfg,
            spec,
            rl,
            learner,
        })
    }
}
