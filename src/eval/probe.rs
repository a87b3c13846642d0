//! Model selection in the online phase: every `finetune.probe_every` steps the current weights
//! fly greedily from validation poses (never an MSF start), and the best of them stand for the
//! run. DQN's greedy policy swings from one thousand steps to the next, so the last step's
//! weights are one draw from that swing, not what the run learnt at its best.

use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::msf::{fly_from, Policy};
use super::starts::{confirm_starts_in, probe_starts_in};
use crate::config::Config;
use crate::env::{SimEnv, SimEnvBuilder};
use crate::model::{self, AlexNetDuel, CheckpointHeader};
use crate::sim::{DronePose, Library};
use crate::store::{load_model, Confirmed, ProbeMark, RunDir, RunState};

pub struct Probe {
    name: String,
    env: SimEnv,
    starts: Vec<DronePose>,
    max_m: f32,
    seed: u64,
    every: u64,
    last: Option<u64>,
}

impl Probe {
    /// The probe of a phase training in `envs` (one environment: the online phase).
    pub fn new(cfg: &Config, lib: &Library, envs: &[&str], every: u64) -> Result<Probe> {
        let [name] = envs else {
            bail!("a probe flies one environment, not {}", envs.len());
        };
        let mut env = SimEnvBuilder::new(cfg, lib, &[name])?
            .agents(cfg.finetune.probe_starts)
            .build()?;
        let starts = probe_starts_in(&mut env, cfg, name)?;
        Ok(Probe {
            name: name.to_string(),
            env,
            starts,
            max_m: cfg.finetune.probe_max_m,
            seed: cfg.seed ^ 0x960B_E5EE_D000_0000,
            every,
            last: None,
        })
    }

    /// Whether the weights at `step` are due for a probe (`finished`: the phase's last step).
    pub fn due(&self, step: u64, finished: bool) -> bool {
        self.last != Some(step) && (step.is_multiple_of(self.every) || finished)
    }

    /// Mean distance `model` flies from the validation poses (each flight capped), with the
    /// same action noise every time, so two weights are compared on the same draws.
    pub fn score(&mut self, cfg: &Config, model: &AlexNetDuel) -> Result<f32> {
        fly(
            &mut self.env,
            cfg,
            &self.starts,
            model,
            self.seed,
            self.max_m,
        )
    }

    /// The mean flight of `model` from the confirmation poses (as `confirm` flies them).
    pub fn confirm_score(&self, cfg: &Config, lib: &Library, model: &AlexNetDuel) -> Result<f32> {
        let (mut env, starts) = self.confirm_poses(cfg, lib)?;
        fly(&mut env, cfg, &starts, model, self.seed, self.max_m)
    }

    fn confirm_poses(&self, cfg: &Config, lib: &Library) -> Result<(SimEnv, Vec<DronePose>)> {
        let mut env = SimEnvBuilder::new(cfg, lib, &[&self.name])?
            .agents(cfg.finetune.confirm_starts)
            .build()?;
        let starts = confirm_starts_in(&mut env, cfg, &self.name)?;
        Ok((env, starts))
    }

    /// Probes the weights at `header.step`; when they beat the best so far they are written to
    /// the run's best weights, and the mark (with the state) at once, so the two always agree.
    /// With `finetune.confirm_top`, the best few probes' weights are kept as candidates too.
    pub fn check(
        &mut self,
        cfg: &Config,
        dir: &RunDir,
        model: &AlexNetDuel,
        header: &CheckpointHeader,
        state: &mut RunState,
    ) -> Result<ProbeMark> {
        let t = Instant::now();
        let mark = ProbeMark {
            step: header.step,
            msf_m: self.score(cfg, model)?,
        };
        self.last = Some(header.step);
        dir.log_probe(&mark)?;
        state.probe_s += t.elapsed().as_secs_f64();
        let best = state.best.is_none_or(|b| mark.msf_m > b.msf_m);
        if best {
            model::save(model, header, &dir.best_weights())?;
            state.best = Some(mark);
        }
        let kept = keep_candidate(cfg, dir, model, header, mark, state)?;
        if best || kept {
            dir.save_state(state)?;
        }
        Ok(mark)
    }

    /// Flies the candidates again from `finetune.confirm_starts` other validation poses and
    /// makes the best of them the run's policy; the maximum of many noisy probes overrates
    /// the weights it picks, a second flight of a few does not. No candidates: nothing to do.
    pub fn confirm(
        &self,
        cfg: &Config,
        lib: &Library,
        dir: &RunDir,
        state: &mut RunState,
    ) -> Result<()> {
        if state.candidates.len() < 2 || state.chosen.is_some() {
            return Ok(());
        }
        let t = Instant::now();
        let (mut env, starts) = self.confirm_poses(cfg, lib)?;
        let mut chosen: Option<Confirmed> = None;
        for c in &state.candidates {
            let (m, _) = load_model(cfg, &dir.candidate_weights(c.step))?;
            let confirm_m = fly(&mut env, cfg, &starts, &m, self.seed, self.max_m)?;
            let mark = Confirmed {
                step: c.step,
                probe_m: c.msf_m,
                confirm_m,
            };
            dir.log_confirm(&mark)?;
            tracing::info!(
                "candidate at step {}: probe {:.1} m, confirmation {:.1} m",
                c.step,
                c.msf_m,
                confirm_m
            );
            if chosen.is_none_or(|b| mark.confirm_m > b.confirm_m) {
                chosen = Some(mark);
            }
        }
        let Some(mark) = chosen else {
            return Ok(());
        };
        // The candidate's file already holds the weights: a rename is atomic and writes nothing.
        std::fs::rename(dir.candidate_weights(mark.step), dir.policy())
            .context("making the chosen candidate the run's policy")?;
        state.chosen = Some(mark);
        state.probe_s += t.elapsed().as_secs_f64();
        dir.save_state(state)?;
        dir.remove_candidates()
    }
}

/// The mean of `model`'s greedy flights from `starts`, each capped at `max_m`, with the action
/// noise of `seed`, the same every time.
fn fly(
    env: &mut SimEnv,
    cfg: &Config,
    starts: &[DronePose],
    model: &AlexNetDuel,
    seed: u64,
    max_m: f32,
) -> Result<f32> {
    env.reseed_drones(seed);
    Ok(fly_from(env, cfg, starts, &Policy::Greedy(model), max_m)?.mean)
}

/// Keeps `mark` among the run's `finetune.confirm_top` best probes (best first, the earlier
/// step first on a tie), with its weights; drops the one it pushes out. Whether the list changed.
fn keep_candidate(
    cfg: &Config,
    dir: &RunDir,
    model: &AlexNetDuel,
    header: &CheckpointHeader,
    mark: ProbeMark,
    state: &mut RunState,
) -> Result<bool> {
    let keep = cfg.finetune.confirm_top;
    if keep < 2 {
        return Ok(false);
    }
    // A resumed run probes its last checkpoint's step again: the new score replaces the old.
    let before = state.candidates.len();
    state.candidates.retain(|c| c.step != mark.step);
    let at = state
        .candidates
        .iter()
        .position(|c| mark.msf_m > c.msf_m)
        .unwrap_or(state.candidates.len());
    if at >= keep {
        return Ok(state.candidates.len() != before);
    }
    model::save(model, header, &dir.candidate_weights(mark.step))?;
    state.candidates.insert(at, mark);
    let cut = keep.min(state.candidates.len());
    for dropped in state.candidates.split_off(cut) {
        let _ = std::fs::remove_file(dir.candidate_weights(dropped.step));
    }
    Ok(true)
}
