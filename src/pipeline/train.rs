//! `train-meta` and `finetune`: the paper's two phases as [`Phase`]s, each in its own run
//! directory, reused when finished and resumed when asked; lastK's threshold from its e2e run.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::names::{e2e_sibling, finetune_run, meta_run};
use crate::config::Config;
use crate::env::{ActionKind, ActionVariant};
use crate::model::TrainType;
use crate::phase::{run_phase, InitWeights, Phase, Schedule, Threshold};
use crate::sim::{Library, Role};
use crate::store::{peak_moving_average, policy_weights, PhaseKind, RunDir, RunState};

pub fn meta_envs(cfg: &Config, lib: &Library) -> Vec<String> {
    if cfg.meta.envs.is_empty() {
        lib.with_role(Role::Meta).map(|e| e.name.clone()).collect()
    } else {
        cfg.meta.envs.clone()
    }
}

/// Skips a finished run, resumes an unfinished one when asked, else starts it.
pub fn run_or_reuse(cfg: &Config, out: &Path, phase: Phase) -> Result<RunState> {
    if let Some(s) = finished_run(out) {
        tracing::info!("{} is finished; reusing it", out.display());
        return Ok(s);
    }
    run_phase(cfg, out, &phase)
}

/// The state of the run in `run`, if it finished.
pub fn finished_run(run: &Path) -> Option<RunState> {
    RunDir {
        path: run.to_path_buf(),
    }
    .state()
    .ok()
    .filter(|s| s.finished)
}

/// A policy for the Tello's moves trained behind another camera flies the drone on pictures
/// it never saw: say so (the `tello` preset has the drone's camera).
fn warn_if_not_the_tello_camera(cfg: &Config) -> Result<()> {
    if cfg.actions.kind != ActionKind::Tello {
        return Ok(());
    }
    let tello = Config::load("tello", &[])?.camera;
    let c = &cfg.camera;
    if (c.fov_h_deg, c.fov_v_deg) != (tello.fov_h_deg, tello.fov_v_deg) {
        tracing::warn!(
            "actions.kind = \"tello\" with a {} x {} degree camera; the Tello's is {} x {} (--config tello, or --set camera.fov_h_deg/fov_v_deg)",
            c.fov_h_deg,
            c.fov_v_deg,
            tello.fov_h_deg,
            tello.fov_v_deg
        );
    }
    Ok(())
}

pub fn meta_phase(cfg: &Config, lib: &Library, resume: bool) -> Phase {
    Phase {
        kind: PhaseKind::Meta,
        envs: meta_envs(cfg, lib),
        train_type: TrainType::E2e,
        steps: cfg.meta.steps,
        switch_every: cfg.meta.switch_every,
        drones: cfg.meta.drones,
        checkpoint_every: cfg.meta.checkpoint_every,
        threshold: None,
        return_window: cfg.finetune.return_window,
        init: InitWeights::Random,
        resume,
        schedule: None,
        probe_every: 0,
        aux_depth: cfg.meta.aux_depth,
    }
}

pub fn train_meta(cfg: &Config, out: &Path, resume: bool) -> Result<RunState> {
    warn_if_not_the_tello_camera(cfg)?;
    let lib = Library::from_config(&cfg.library)?;
    run_phase(cfg, out, &meta_phase(cfg, &lib, resume))
}

pub struct FinetuneArgs<'a> {
    pub meta: &'a Path,
    pub env: &'a str,
    pub train_type: TrainType,
    pub out: &'a Path,
    pub resume: bool,
    /// The e2e run whose peak moving-average return lastK must reach.
    pub threshold_from: Option<&'a Path>,
}

/// A finished e2e run (the only kind that can set lastK's threshold) and its state.
pub fn finished_e2e(run: &Path) -> Result<(RunDir, RunState)> {
    let dir = RunDir {
        path: run.to_path_buf(),
    };
    let s = dir.state()?;
    if s.train_type != TrainType::E2e || !s.finished {
        bail!("{} is not a finished e2e run", run.display());
    }
    Ok((dir, s))
}

/// What a lastK run must reach: the peak of a finished e2e run's moving-average return over
/// `window` episodes (its final value would do as well if DQN's return settled, but it swings
/// by a factor of two from one thousand steps to the next here, and a threshold taken in a dip
/// would stop lastK before it learnt anything); with `probe`, also e2e's best probe flight.
pub fn e2e_threshold(run: &Path, window: usize, probe: bool) -> Result<Threshold> {
    let (dir, state) = finished_e2e(run)?;
    let returns: Vec<f32> = dir.episodes()?.iter().map(|e| e.ret).collect();
    let return_ma = peak_moving_average(&returns, window)
        .with_context(|| format!("{} recorded no episodes", run.display()))?;
    let probe_m = match (probe, state.best) {
        (false, _) => None,
        (true, Some(b)) => Some(b.msf_m),
        (true, None) => bail!(
            "{} was not probed, so it sets no probe threshold (finetune.threshold_probe): rerun it with finetune.probe_every > 0, or set finetune.threshold_probe = false",
            run.display()
        ),
    };
    Ok(Threshold { return_ma, probe_m })
}

pub fn finetune(cfg: &Config, a: &FinetuneArgs) -> Result<RunState> {
    run_phase(cfg, a.out, &finetune_phase(cfg, a)?)
}

/// The online phase: meta weights in, the train type's layers trained, the fine-tune budget,
/// exploration and training cadence, and (for lastK) the e2e return to reach.
pub fn finetune_phase(cfg: &Config, a: &FinetuneArgs) -> Result<Phase> {
    let meta = policy_weights(a.meta);
    if !meta.exists() {
        bail!(
            "no meta weights at {} (run `navrl train-meta` first)",
            meta.display()
        );
    }
    let threshold = match (a.train_type, a.threshold_from) {
        (TrainType::E2e, _) | (_, None) => None,
        (_, Some(run)) => Some(e2e_threshold(
            run,
            cfg.finetune.return_window,
            cfg.finetune.threshold_probe,
        )?),
    };
    let phase = Phase {
        kind: PhaseKind::Finetune,
        envs: vec![a.env.to_string()],
        train_type: a.train_type,
        steps: match a.train_type {
            TrainType::E2e => cfg.finetune.e2e_steps.unwrap_or(cfg.finetune.steps),
            TrainType::Last(_) => cfg.finetune.steps,
        },
        switch_every: 0,
        drones: cfg.finetune.drones,
        checkpoint_every: cfg.finetune.checkpoint_every,
        threshold,
        return_window: cfg.finetune.return_window,
        init: InitWeights::Checkpoint(meta),
        resume: a.resume,
        schedule: Some(Schedule {
            wait_before_train: cfg.finetune.wait_before_train,
            epsilon_saturation: cfg.finetune.epsilon_saturation,
            greedy_start: cfg.finetune.greedy_start,
            train_every: match a.train_type {
                TrainType::E2e => cfg.rl.train_every,
                TrainType::Last(_) => cfg.finetune.lastk_train_every.unwrap_or(cfg.rl.train_every),
            },
        }),
        probe_every: cfg.finetune.probe_every,
        aux_depth: 0.0,
    };
    Ok(phase)
}

/// Fine-tunes `out/meta` into `out/<env>-<variant>-<tt>` (lastK against the sibling e2e run),
/// or returns the finished run already there.
pub fn finetune_or_reuse(
    cfg: &Config,
    out: &Path,
    env: &str,
    variant: ActionVariant,
    tt: TrainType,
    resume: bool,
) -> Result<RunState> {
    let out_dir = finetune_run(out, env, variant, tt);
    let e2e_dir = finetune_run(out, env, variant, TrainType::E2e);
    let args = FinetuneArgs {
        meta: &meta_run(out),
        env,
        train_type: tt,
        out: &out_dir,
        resume,
        threshold_from: (tt != TrainType::E2e).then_some(e2e_dir.as_path()),
    };
    run_or_reuse(cfg, &out_dir, finetune_phase(cfg, &args)?)
}

/// The e2e run whose threshold a lastK run in `out` takes by default: the finished e2e
/// sibling of the same environment and action space, if there is one.
pub fn sibling_threshold(
    out: &Path,
    env: &str,
    variant: ActionVariant,
    tt: TrainType,
) -> Option<PathBuf> {
    let sibling = e2e_sibling(out, env, variant);
    (tt != TrainType::E2e && finished_e2e(&sibling).is_ok()).then_some(sibling)
}
