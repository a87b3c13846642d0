//! Model selection in the online phase: every `finetune.probe_every` steps the current weights
//! fly greedily from validation poses (never an MSF start), and the best of them stand for the
//! run. DQN's greedy policy swings from one thousand steps to the next, so the last step's
//! weights are one draw from that swing, not what the run learnt at its best.

use std::time::Instant;

use anyhow::{bail, Result};

use super::msf::{fly_from, probe_starts_in, Policy};
use super::run_dir::{ProbeMark, RunDir, RunState};
use crate::config::Config;
use crate::env::{SimEnv, SimEnvBuilder};
use crate::model::{self, AlexNetDuel, CheckpointHeader};
use crate::sim::{DronePose, Library};

pub struct Probe {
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
        self.last != Some(step) && (step % self.every == 0 || finished)
    }

    /// Mean distance `model` flies from the validation poses (each flight capped), with the
    /// same action noise every time, so two weights are compared on the same draws.
    pub fn score(&mut self, cfg: &Config, model: &AlexNetDuel) -> Result<f32> {
        self.env.reseed_drones(self.seed);
        let r = fly_from(
            &mut self.env,
            cfg,
            &self.starts,
            &Policy::Greedy(model),
            self.max_m,
        )?;
        Ok(r.mean)
    }

    /// Probes the weights at `header.step`; when they beat the best so far they are written to
    /// the run's best weights, and the mark (with the state) at once, so the two always agree.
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
        if state.best.is_none_or(|b| mark.msf_m > b.msf_m) {
            model::save(model, header, &dir.best_weights())?;
            state.best = Some(mark);
            dir.save_state(state)?;
        }
        Ok(mark)
    }
}
