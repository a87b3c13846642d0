//! One training phase, the loop both `train-meta` and `finetune` run: Algorithm 1 over one or
//! several environments through [`PhaseLoop`], with the run directory's hooks (checkpoints,
//! metrics, probes, Ctrl-C, lastK's threshold) and `--resume`. `fly` runs the same loop with
//! a drone's hooks.

mod board;
pub mod hooks;
mod rules;
mod run_hooks;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use burn::prelude::Device;

pub use hooks::{
    Checkpointer, Driver, Evaluator, Next, PhaseLoop, Recorder, Round, StepBudget, StopRule,
};

pub use board::Board;
pub use rules::{CtrlC, Threshold};
use run_hooks::{world_at, RunHooks, RunParts};

use crate::config::Config;
use crate::env::{SimEnv, SimEnvBuilder};
use crate::eval::add_training_starts;
use crate::interrupt;
use crate::model::{self, AlexNetDuel, NetSpec, TrainType};
use crate::rl::{Learner, Trainer};
use crate::sim::Library;
use crate::store::{PhaseKind, RunDir, RunState};

/// Where a phase's initial weights come from.
#[derive(Debug, Clone)]
pub enum InitWeights {
    /// Seeded random initialisation (plus `model.conv_weights` when configured).
    Random,
    /// A checkpoint, e.g. the meta weights.
    Checkpoint(PathBuf),
}

#[derive(Debug, Clone)]
pub struct Phase {
    pub kind: PhaseKind,
    pub envs: Vec<String>,
    pub train_type: TrainType,
    pub steps: u64,
    /// Switch environments every this many steps (0: never).
    pub switch_every: u64,
    pub drones: usize,
    pub checkpoint_every: u64,
    /// Stop once this is reached (lastK against e2e).
    pub threshold: Option<Threshold>,
    pub return_window: usize,
    pub init: InitWeights,
    pub resume: bool,
    /// Exploration and training cadence replacing the config's `rl` values for this phase.
    pub schedule: Option<Schedule>,
    /// Probe the weights every this many steps and keep the best (0: never; see `eval::Probe`).
    pub probe_every: u64,
    /// Weight of the auxiliary depth loss (0: none; see `rl::AuxDepth`).
    pub aux_depth: f32,
}

/// The exploration schedule and training cadence of a phase (the online phase has its own: it
/// starts from trained weights, and lastK's training steps are cheap).
#[derive(Debug, Clone)]
pub struct Schedule {
    pub wait_before_train: u64,
    pub epsilon_saturation: u64,
    pub greedy_start: f32,
    pub train_every: u64,
}

/// What a training phase's hooks share: the run's state and every episode's return so far.
pub struct RunLedger {
    pub state: RunState,
    pub returns: Vec<f32>,
    /// The run's TensorBoard file (`log.tensorboard`).
    pub board: Option<Board>,
}

fn initial_model(
    cfg: &Config,
    spec: &NetSpec,
    init: &InitWeights,
    device: &Device,
) -> Result<AlexNetDuel> {
    match init {
        InitWeights::Random => {
            let mut m = AlexNetDuel::init(spec, cfg.seed, device);
            if let Some(p) = &cfg.model.conv_weights {
                let n = model::load_conv_weights(&mut m, p)?;
                tracing::info!("loaded {n} convolution tensors from {}", p.display());
            }
            Ok(m)
        }
        InitWeights::Checkpoint(p) => Ok(model::load(p, spec, device)
            .with_context(|| format!("loading initial weights {}", p.display()))?
            .0),
    }
}

/// The config with a phase's own exploration and cadence in `[rl]`.
fn with_schedule(cfg: &Config, schedule: Option<&Schedule>) -> Config {
    let mut cfg = cfg.clone();
    if let Some(e) = schedule {
        cfg.rl.wait_before_train = e.wait_before_train;
        cfg.rl.epsilon_saturation = e.epsilon_saturation;
        cfg.rl.greedy_start = e.greedy_start;
        cfg.rl.train_every = e.train_every;
    }
    cfg
}

/// The learner and trainer of a phase, from its initial weights or the run's checkpoint.
fn build_trainer(
    cfg: &Config,
    spec: &NetSpec,
    phase: &Phase,
    dir: &RunDir,
    prior: Option<&RunState>,
    env: &SimEnv,
) -> Result<Trainer> {
    let device = model::device_of(&cfg.model)?;
    let model = match prior {
        // Stopped after the first probe saved its state and before the first checkpoint: the
        // weights of step 0 are the initial ones, made again from the same seed.
        Some(s) if s.step == 0 && !dir.weights().exists() => {
            tracing::info!(
                "{}: no checkpoint yet, the run starts from its initial weights",
                dir.path.display()
            );
            initial_model(cfg, spec, &phase.init, &device)?
        }
        Some(s) => {
            let (m, h) = model::load(&dir.weights(), spec, &device)?;
            if h.step != s.step {
                // Stopped between the weights' rename and the state's: the weights are one
                // checkpoint ahead of the state, which the run goes on from.
                tracing::warn!(
                    "{}: the weights are of step {} and the state of step {}; resuming at the state's",
                    dir.path.display(),
                    h.step,
                    s.step
                );
            }
            m
        }
        None => initial_model(cfg, spec, &phase.init, &device)?,
    };
    let mut learner = Learner::new(model, spec.clone(), phase.train_type, &cfg.rl, &device)?;
    if phase.aux_depth > 0.0 {
        learner = learner.with_aux_depth(cfg.actions.grid as usize, phase.aux_depth, cfg.seed)?;
        if prior.is_some() {
            tracing::warn!("the auxiliary depth head is not checkpointed: it restarts from a fresh initialisation");
        }
    }
    let mut trainer = Trainer::new(learner, &cfg.rl, env, cfg.seed)?;
    if let Some(s) = prior {
        trainer.step = s.step;
        trainer.episodes = s.episodes;
    }
    Ok(trainer)
}

/// Runs (or resumes) a phase into `out`; returns its final state.
pub fn run_phase(cfg: &Config, out: &Path, phase: &Phase) -> Result<RunState> {
    interrupt::install();
    let cfg = &with_schedule(cfg, phase.schedule.as_ref());
    let (dir, prior) = RunDir::open(out, cfg, phase.resume)?;
    let spec = cfg.net_spec()?;
    let lib = Library::from_config(&cfg.library)?;
    let names: Vec<&str> = phase.envs.iter().map(|s| s.as_str()).collect();
    let mut env: SimEnv = SimEnvBuilder::new(cfg, &lib, &names)?
        .agents(phase.drones)
        .build()?;
    add_training_starts(&mut env, cfg, &names)?;
    let mut trainer = build_trainer(cfg, &spec, phase, &dir, prior.as_ref(), &env)?;
    if prior.is_some() {
        tracing::warn!(
            "resuming {} at step {}: the replay is not checkpointed and refills from empty",
            out.display(),
            trainer.step
        );
    }
    let w0 = world_at(trainer.step, phase.switch_every, env.world_count());
    env.switch_world(w0)?;
    trainer.set_context(w0, &env)?;
    let mut ledger = RunLedger {
        state: prior.unwrap_or_else(|| RunState::start(phase.kind, phase.train_type, &phase.envs)),
        returns: dir.episodes()?.iter().map(|e| e.ret).collect(),
        board: dir.events(cfg)?.map(|ev| {
            Board::new(
                ev,
                cfg.log.image_every,
                cfg.actions.grid as usize,
                trainer.step,
            )
        }),
    };
    let run = RunParts {
        cfg,
        spec: &spec,
        dir: &dir,
        lib: &lib,
        names: &names,
    };
    let mut hooks = RunHooks::new(&run, phase, trainer.step, ledger.state.train_s)?;
    hooks.start(&trainer, &mut ledger)?;
    let stop = hooks
        .phase_loop()
        .run(&mut trainer, &mut env, &mut ledger)?;
    hooks.finish(stop, &trainer, &mut ledger)?;
    let state = ledger.state;
    tracing::info!(
        "{} {}: {} steps, {} episodes, stopped by {}",
        phase.kind,
        phase.train_type,
        state.step,
        state.episodes,
        state.stop_reason
    );
    Ok(state)
}
