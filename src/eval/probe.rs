//! Model selection in the online phase: every `finetune.probe_every` steps the current weights
//! fly greedily from validation poses (never an MSF start), and the best of them stand for the
//! run. DQN's greedy policy swings from one thousand steps to the next, so the last step's
//! weights are one draw from that swing, not what the run learnt at its best.

use std::thread::JoinHandle;
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::msf::{fly_from, Policy};
use super::starts::{confirm_starts_in, probe_starts_in};
use crate::config::Config;
use crate::durable;
use crate::env::{SimEnv, SimEnvBuilder};
use crate::model::{self, kernels_inline, AlexNetDuel, CheckpointHeader};
use crate::sim::{DronePose, Library};
use crate::store::{load_model, Confirmed, ProbeMark, RunDir, RunState};

pub struct Probe {
    name: String,
    /// The probe's own drones and poses; `None` while a probe flies them on its thread.
    flights: Option<Flights>,
    pending: Option<Pending>,
    seed: u64,
    max_m: f32,
    every: u64,
    last: Option<u64>,
}

/// What a probe flies: its environment (one drone per validation pose) and the poses.
struct Flights {
    env: SimEnv,
    starts: Vec<DronePose>,
}

/// What a probe's thread hands back: its flights, the weights it flew, their score and the
/// seconds it took.
type Landed = (Flights, AlexNetDuel, Result<f32>, f64);

/// A probe flying on its own thread the weights as they were at `header.step`.
struct Pending {
    header: CheckpointHeader,
    thread: JoinHandle<Landed>,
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
            flights: Some(Flights { env, starts }),
            pending: None,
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

    /// Whether a probe is flying and its result not yet taken in by [`settle`](Self::settle).
    pub fn pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Mean distance `model` flies from the validation poses (each flight capped), with the
    /// same action noise every time, so two weights are compared on the same draws.
    pub fn score(&mut self, cfg: &Config, model: &AlexNetDuel) -> Result<f32> {
        let (seed, max_m) = (self.seed, self.max_m);
        let f = (self.flights.as_mut())
            .context("the probe's drones are still flying: settle the pending probe first")?;
        fly(&mut f.env, cfg, &f.starts, model, seed, max_m)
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

    /// Starts probing the weights at `header.step` on a thread of its own, with the kernels
    /// inline there, while training goes on: the probe flies a copy of the weights as they are
    /// now. A probe still pending is settled first by the caller.
    pub fn launch(
        &mut self,
        cfg: &Config,
        model: &AlexNetDuel,
        header: &CheckpointHeader,
    ) -> Result<()> {
        if self.pending.is_some() {
            bail!("a probe is already flying");
        }
        let mut f = self
            .flights
            .take()
            .context("the probe's drones are flying")?;
        let (cfg, model, seed, max_m) = (cfg.clone(), model.clone(), self.seed, self.max_m);
        let cap = navrl_kernels::simd::thread_cap();
        let thread = std::thread::Builder::new()
            .name("navrl-probe".into())
            .spawn(move || {
                let t = Instant::now();
                let score = navrl_kernels::simd::capped(cap, || {
                    kernels_inline(|| fly(&mut f.env, &cfg, &f.starts, &model, seed, max_m))
                });
                (f, model, score, t.elapsed().as_secs_f64())
            })
            .context("starting the probe's thread")?;
        self.last = Some(header.step);
        self.pending = Some(Pending {
            header: header.clone(),
            thread,
        });
        Ok(())
    }

    /// Waits for the pending probe, if any, and takes its result in: logged, and when it beats
    /// the best so far its weights are written to the run's best weights, and the mark (with
    /// the state) at once, so the two always agree. With `finetune.confirm_top`, the best few
    /// probes' weights are kept as candidates too.
    pub fn settle(
        &mut self,
        cfg: &Config,
        dir: &RunDir,
        state: &mut RunState,
    ) -> Result<Option<ProbeMark>> {
        let Some(p) = self.pending.take() else {
            return Ok(None);
        };
        let (flights, flown, score, seconds) = match p.thread.join() {
            Ok(r) => r,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        self.flights = Some(flights);
        let mark = ProbeMark {
            step: p.header.step,
            msf_m: score?,
        };
        dir.log_probe(&mark)?;
        state.probe_s += seconds;
        let best = state.best.is_none_or(|b| mark.msf_m > b.msf_m);
        if best {
            model::save(&flown, &p.header, &dir.best_weights())?;
            state.best = Some(mark);
        }
        let kept = keep_candidate(cfg, dir, &flown, &p.header, mark, state)?;
        if best || kept {
            dir.save_state(state)?;
        }
        Ok(Some(mark))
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
        // The candidate's file already holds the weights: linked, not written. It is kept until
        // the state names the choice, so a run killed in between confirms again.
        durable::publish_copy(&dir.candidate_weights(mark.step), &dir.policy())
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
