//! The training phase's hooks over a run directory: the world schedule (Algorithm 1's
//! switching), the recorder (episodes, step lines, the progress bar), the probe as evaluator,
//! and the checkpointer (weights and state, train time summed over resumes).

use std::time::Instant;

use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};

use super::hooks::{Checkpointer, Driver, Evaluator, Next, Recorder, Round};
use super::RunLedger;
use crate::config::Config;
use crate::env::SimEnv;
use crate::eval::Probe;
use crate::model::{self, NetSpec, TrainType};
use crate::rl::Trainer;
use crate::store::{header, moving_average, RunDir, RunStop, StepLine};

/// The world a step trains in: the next every `switch_every` steps (0: the first only).
pub(super) fn world_at(step: u64, switch_every: u64, worlds: usize) -> usize {
    step.checked_div(switch_every)
        .map_or(0, |k| (k as usize) % worlds)
}

/// Switches the environment's world on Algorithm 1's schedule.
pub(super) struct WorldSchedule {
    pub switch_every: u64,
}

impl Driver<SimEnv, RunLedger, RunStop> for WorldSchedule {
    fn next(
        &mut self,
        t: &mut Trainer,
        env: &mut SimEnv,
        _: &mut RunLedger,
    ) -> Result<Next<RunStop>> {
        let w = world_at(t.step, self.switch_every, env.world_count());
        if w != env.current_world() {
            env.switch_world(w)?;
            t.set_context(w, env)?;
        }
        Ok(Next::Step(vec![]))
    }
}

/// Episodes and step lines into the run directory, and the progress bar.
pub(super) struct RunRecorder<'a> {
    pub dir: &'a RunDir,
    pub envs: &'a [String],
    pub window: usize,
    pub bar: ProgressBar,
    since: (Instant, u64),
    last_loss: Option<f32>,
    last_aux: Option<f32>,
}

impl<'a> RunRecorder<'a> {
    pub fn new(
        dir: &'a RunDir,
        envs: &'a [String],
        window: usize,
        steps: u64,
        prefix: String,
        at: u64,
    ) -> Self {
        let bar = ProgressBar::new(steps);
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}<{eta_precise}] {wide_bar} {pos}/{len} {msg}",
            )
            .expect("valid template"),
        );
        bar.set_prefix(prefix);
        bar.set_position(at);
        RunRecorder {
            dir,
            envs,
            window,
            bar,
            since: (Instant::now(), at),
            last_loss: None,
            last_aux: None,
        }
    }
}

/// Step lines and the bar's message every this many steps.
const LOG_EVERY: u64 = 200;

impl<E> Recorder<E, RunLedger> for RunRecorder<'_> {
    fn record(&mut self, t: &Trainer, _: &E, l: &mut RunLedger, round: Round<'_>) -> Result<()> {
        let Some(report) = round.report else {
            return Ok(());
        };
        self.last_loss = report.loss.or(self.last_loss);
        self.last_aux = report.aux_loss.or(self.last_aux);
        for e in &report.episodes {
            self.dir.log_episode(e, &self.envs[e.context])?;
            l.returns.push(e.ret);
        }
        if t.step.is_multiple_of(LOG_EVERY) {
            let ma = moving_average(&l.returns, self.window);
            let (at, step) = self.since;
            let sps = (t.step - step) as f32 / at.elapsed().as_secs_f32().max(1e-6);
            self.since = (Instant::now(), t.step);
            self.dir.log_step(&StepLine {
                step: t.step,
                loss: self.last_loss,
                aux_loss: self.last_aux,
                greedy: report.greedy,
                steps_per_s: sps,
                return_ma: ma,
            })?;
            self.bar.set_message(format!(
                "{sps:.0} steps/s, return {:.2}, greedy {:.2}",
                ma.unwrap_or(0.0),
                report.greedy
            ));
        }
        self.bar.set_position(t.step);
        Ok(())
    }
}

/// The probe as the phase's evaluator: due every `probe_every` steps and at the end.
pub(super) struct ProbeEvaluator<'a> {
    pub probe: Probe,
    pub cfg: &'a Config,
    pub spec: &'a NetSpec,
    pub train_type: TrainType,
    pub dir: &'a RunDir,
}

impl Evaluator<RunLedger> for ProbeEvaluator<'_> {
    fn evaluate(&mut self, t: &Trainer, l: &mut RunLedger, finished: bool) -> Result<()> {
        if !self.probe.due(t.step, finished) {
            return Ok(());
        }
        let h = header(self.cfg, self.spec, self.train_type, t.step);
        let m = self
            .probe
            .check(self.cfg, self.dir, t.learner.model(), &h, &mut l.state)?;
        tracing::debug!("probe at step {}: {:.1} m", m.step, m.msf_m);
        Ok(())
    }
}

/// Writes the weights and the run state; train time adds up over resumes.
pub(super) struct Saver<'a> {
    pub cfg: &'a Config,
    pub spec: &'a NetSpec,
    pub dir: &'a RunDir,
    pub train_type: TrainType,
    pub every: u64,
    pub window: usize,
    pub prior_train_s: f64,
    pub started: Instant,
}

impl Checkpointer<RunLedger> for Saver<'_> {
    fn every(&self) -> u64 {
        self.every
    }

    fn save(&mut self, t: &Trainer, l: &mut RunLedger, finished: bool) -> Result<()> {
        model::save(
            t.learner.model(),
            &header(self.cfg, self.spec, self.train_type, t.step),
            &self.dir.weights(),
        )?;
        let state = &mut l.state;
        state.step = t.step;
        state.episodes = t.episodes;
        state.finished = finished;
        state.train_s = self.prior_train_s + self.started.elapsed().as_secs_f64();
        state.final_return_ma = moving_average(&l.returns, self.window);
        self.dir.save_state(state)
    }
}
