//! One training phase, the loop both `train-meta` and `finetune` run: Algorithm 1 over one or
//! several environments, with checkpoints, metrics, Ctrl-C and `--resume`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use burn::prelude::Device;
use indicatif::{ProgressBar, ProgressStyle};

use super::interrupt;
use super::probe::Probe;
use super::run_dir::{moving_average, RunDir, RunState, StepLine};
use crate::config::Config;
use crate::env::{SimEnv, SimEnvBuilder};
use crate::model::{self, AlexNetDuel, CheckpointHeader, NetSpec, TrainType};
use crate::rl::{Learner, Trainer};
use crate::sim::Library;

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
    /// "meta" or "finetune".
    pub name: String,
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
    /// Probe the weights every this many steps and keep the best (0: never; see `probe`).
    pub probe_every: u64,
    /// Weight of the auxiliary depth loss (0: none; see `rl::AuxDepth`).
    pub aux_depth: f32,
}

/// lastK's bar, set by the e2e run of the same environment and action space.
#[derive(Debug, Clone, Copy)]
pub struct Threshold {
    /// The moving-average return to reach (over the phase's `return_window` episodes).
    pub return_ma: f32,
    /// And, when set, the probe flight (m) the run's best probe must reach as well.
    pub probe_m: Option<f32>,
}

impl Threshold {
    fn reached(&self, return_ma: f32, state: &RunState) -> bool {
        return_ma >= self.return_ma
            && self
                .probe_m
                .is_none_or(|p| state.best.is_some_and(|b| b.msf_m >= p))
    }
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

pub fn load_model(cfg: &Config, path: &Path) -> Result<(AlexNetDuel, CheckpointHeader)> {
    let spec = cfg.net_spec()?;
    let device = model::device_for(cfg.model.backend)?;
    model::load(path, &spec, &device)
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

fn world_at(step: u64, switch_every: u64, worlds: usize) -> usize {
    step.checked_div(switch_every)
        .map_or(0, |k| (k as usize) % worlds)
}

/// Runs (or resumes) a phase into `out`; returns its final state.
pub fn run_phase(cfg: &Config, out: &Path, phase: &Phase) -> Result<RunState> {
    interrupt::install();
    let mut cfg = cfg.clone();
    if let Some(e) = &phase.schedule {
        cfg.rl.wait_before_train = e.wait_before_train;
        cfg.rl.epsilon_saturation = e.epsilon_saturation;
        cfg.rl.greedy_start = e.greedy_start;
        cfg.rl.train_every = e.train_every;
    }
    let cfg = &cfg;
    let (dir, prior) = RunDir::open(out, cfg, phase.resume)?;
    let spec = cfg.net_spec()?;
    let lib = Library::load(&cfg.library.env_dirs)?;
    let names: Vec<&str> = phase.envs.iter().map(|s| s.as_str()).collect();
    let mut env: SimEnv = SimEnvBuilder::new(cfg, &lib, &names)?
        .agents(phase.drones)
        .build()?;
    super::msf::add_training_starts(&mut env, cfg, &names)?;
    let device = model::device_for(cfg.model.backend)?;
    let model = match &prior {
        Some(_) => model::load(&dir.weights(), &spec, &device)?.0,
        None => initial_model(cfg, &spec, &phase.init, &device)?,
    };
    let mut learner = Learner::new(model, spec.clone(), phase.train_type, &cfg.rl, &device)?;
    if phase.aux_depth > 0.0 {
        learner = learner.with_aux_depth(cfg.actions.grid as usize, phase.aux_depth, cfg.seed)?;
        if prior.is_some() {
            tracing::warn!("the auxiliary depth head is not checkpointed: it restarts from a fresh initialisation");
        }
    }
    let mut trainer = Trainer::new(learner, &cfg.rl, &env, cfg.seed)?;
    let mut state = prior
        .clone()
        .unwrap_or_else(|| RunState::start(&phase.name, phase.train_type, &phase.envs));
    let mut returns: Vec<f32> = dir.episodes()?.iter().map(|e| e.ret).collect();
    if prior.is_some() {
        trainer.step = state.step;
        trainer.episodes = state.episodes;
        tracing::warn!(
            "resuming {} at step {}: the replay is not checkpointed and refills from empty",
            out.display(),
            state.step
        );
    }
    let w0 = world_at(trainer.step, phase.switch_every, env.world_count());
    env.switch_world(w0)?;
    trainer.set_context(w0, &env)?;

    let bar = ProgressBar::new(phase.steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}<{eta_precise}] {wide_bar} {pos}/{len} {msg}",
        )
        .expect("valid template"),
    );
    bar.set_prefix(format!("{} {}", phase.name, phase.train_type));
    bar.set_position(trainer.step);
    let started = Instant::now();
    let saver = Saver {
        cfg,
        spec: &spec,
        dir: &dir,
        phase,
        prior_train_s: state.train_s,
        started,
    };
    let mut probe = match phase.probe_every {
        0 => None,
        every => Some(Probe::new(cfg, &lib, &names, every)?),
    };
    let mut probe_at = |trainer: &Trainer, state: &mut RunState, last: bool| -> Result<()> {
        match &mut probe {
            Some(p) if p.due(trainer.step, last) => {
                let h = header(cfg, &spec, phase.train_type, trainer.step);
                let m = p.check(cfg, &dir, trainer.learner.model(), &h, state)?;
                tracing::debug!("probe at step {}: {:.1} m", m.step, m.msf_m);
                Ok(())
            }
            _ => Ok(()),
        }
    };
    if state.best.is_none() {
        probe_at(&trainer, &mut state, false)?;
    }
    let (mut window_start, mut window_step) = (Instant::now(), trainer.step);
    let (mut last_loss, mut last_aux) = (None, None);
    state.stop_reason = "budget".into();
    while trainer.step < phase.steps {
        if interrupt::requested() {
            state.stop_reason = "interrupted".into();
            break;
        }
        let w = world_at(trainer.step, phase.switch_every, env.world_count());
        if w != env.current_world() {
            env.switch_world(w)?;
            trainer.set_context(w, &env)?;
        }
        let report = trainer.step(&mut env)?;
        last_loss = report.loss.or(last_loss);
        last_aux = report.aux_loss.or(last_aux);
        for e in &report.episodes {
            dir.log_episode(e, &phase.envs[e.context])?;
            returns.push(e.ret);
        }
        let ma = moving_average(&returns, phase.return_window);
        if let (Some(t), Some(m)) = (phase.threshold, ma) {
            if returns.len() >= phase.return_window
                && !report.episodes.is_empty()
                && t.reached(m, &state)
            {
                state.stop_reason = "threshold".into();
                break;
            }
        }
        if trainer.step % 200 == 0 {
            let sps = (trainer.step - window_step) as f32
                / window_start.elapsed().as_secs_f32().max(1e-6);
            (window_start, window_step) = (Instant::now(), trainer.step);
            dir.log_step(&StepLine {
                step: trainer.step,
                loss: last_loss,
                aux_loss: last_aux,
                greedy: report.greedy,
                steps_per_s: sps,
                return_ma: ma,
            })?;
            bar.set_message(format!(
                "{sps:.0} steps/s, return {:.2}, greedy {:.2}",
                ma.unwrap_or(0.0),
                report.greedy
            ));
        }
        bar.set_position(trainer.step);
        probe_at(&trainer, &mut state, false)?;
        if trainer.step % phase.checkpoint_every == 0 {
            saver.save(&trainer, &mut state, &returns, false)?;
        }
    }
    bar.finish_and_clear();
    let done = state.stop_reason != "interrupted";
    if done {
        probe_at(&trainer, &mut state, true)?;
        if let Some(p) = &probe {
            p.confirm(cfg, &lib, &dir, &mut state)?;
        }
    }
    saver.save(&trainer, &mut state, &returns, done)?;
    tracing::info!(
        "{} {}: {} steps, {} episodes, stopped by {}",
        phase.name,
        phase.train_type,
        state.step,
        state.episodes,
        state.stop_reason
    );
    Ok(state)
}

/// Writes the weights and the run state; train time adds up over resumes.
struct Saver<'a> {
    cfg: &'a Config,
    spec: &'a NetSpec,
    dir: &'a RunDir,
    phase: &'a Phase,
    prior_train_s: f64,
    started: Instant,
}

impl Saver<'_> {
    fn save(
        &self,
        trainer: &Trainer,
        state: &mut RunState,
        returns: &[f32],
        finished: bool,
    ) -> Result<()> {
        model::save(
            trainer.learner.model(),
            &header(self.cfg, self.spec, self.phase.train_type, trainer.step),
            &self.dir.weights(),
        )?;
        state.step = trainer.step;
        state.episodes = trainer.episodes;
        state.finished = finished;
        state.train_s = self.prior_train_s + self.started.elapsed().as_secs_f64();
        state.final_return_ma = moving_average(returns, self.phase.return_window);
        self.dir.save_state(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::run_dir::ProbeMark;

    fn state(best: Option<f32>) -> RunState {
        RunState {
            best: best.map(|msf_m| ProbeMark { step: 0, msf_m }),
            ..RunState::start("finetune", TrainType::Last(4), &[])
        }
    }

    #[test]
    fn the_probe_threshold_needs_both_return_and_flight() {
        let ret = Threshold {
            return_ma: 2.0,
            probe_m: None,
        };
        assert!(ret.reached(2.0, &state(None)));
        assert!(!ret.reached(1.9, &state(Some(99.0))));
        let both = Threshold {
            probe_m: Some(10.0),
            ..ret
        };
        assert!(!both.reached(3.0, &state(None)));
        assert!(!both.reached(3.0, &state(Some(9.9))));
        assert!(!both.reached(1.0, &state(Some(11.0))));
        assert!(both.reached(3.0, &state(Some(10.0))));
    }
}
