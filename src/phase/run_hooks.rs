//! The training phase's hooks over a run directory: the world schedule (Algorithm 1's
//! switching), the recorder (episodes, step lines, the progress bar), the probe as evaluator,
//! and the checkpointer (weights and state, train time summed over resumes).

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};

use super::hooks::{
    Checkpointer, Driver, Evaluator, Next, PhaseLoop, Recorder, Round, StepBudget, StopRule,
};
use super::rules::{CtrlC, ThresholdRule};
use super::{Phase, RunLedger};
use crate::config::Config;
use crate::env::{Environment, SimEnv};
use crate::eval::Probe;
use crate::model::{self, NetSpec, TrainType};
use crate::rl::{StepReport, Trainer};
use crate::sim::Library;
use crate::store::{header, moving_average, RunDir, RunStop, StepLine};
use crate::tfevents::Value;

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

/// Episodes and step lines into the run directory, and the progress bar; without a terminal
/// (a batch job's log file), where the bar draws nothing, a progress line in the log instead.
pub(super) struct RunRecorder<'a> {
    pub dir: &'a RunDir,
    pub envs: &'a [String],
    pub window: usize,
    pub bar: ProgressBar,
    /// The learning rate, for TensorBoard.
    pub lr: f64,
    since: (Instant, u64),
    last_loss: Option<f32>,
    last_aux: Option<f32>,
    lines: Option<ProgressLines>,
}

/// Progress lines for a log no one watches live: the first at the first step line, then at
/// most one every [`LINE_EVERY`].
struct ProgressLines {
    prefix: String,
    steps: u64,
    start: (Instant, u64),
    last: Option<Instant>,
}

const LINE_EVERY: Duration = Duration::from_secs(30);

impl ProgressLines {
    fn log(&mut self, step: u64, sps: f32, return_ma: Option<f32>, greedy: f32) {
        if self.last.is_some_and(|t| t.elapsed() < LINE_EVERY) {
            return;
        }
        self.last = Some(Instant::now());
        let (t0, s0) = self.start;
        let rate = (step - s0) as f64 / t0.elapsed().as_secs_f64().max(1e-6);
        let eta = (self.steps.saturating_sub(step) as f64 / rate.max(1e-9)) as u64;
        tracing::info!(
            "{}: step {step}/{} ({:.0}%), {sps:.0} steps/s, ETA {}:{:02}:{:02}, return {}, greedy {greedy:.2}",
            self.prefix,
            self.steps,
            100.0 * step as f64 / self.steps.max(1) as f64,
            eta / 3600,
            eta / 60 % 60,
            eta % 60,
            return_ma.map_or("-".into(), |r| format!("{r:.2}")),
        );
    }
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
        let lines = (!std::io::stderr().is_terminal()).then(|| ProgressLines {
            prefix: prefix.clone(),
            steps,
            start: (Instant::now(), at),
            last: None,
        });
        bar.set_prefix(prefix);
        bar.set_position(at);
        RunRecorder {
            dir,
            envs,
            window,
            bar,
            lr: 0.0,
            since: (Instant::now(), at),
            last_loss: None,
            last_aux: None,
            lines,
        }
    }
}

/// Step lines and the bar's message every this many steps.
const LOG_EVERY: u64 = 200;

impl<E: Environment> Recorder<E, RunLedger> for RunRecorder<'_> {
    fn record(&mut self, t: &Trainer, env: &E, l: &mut RunLedger, round: Round<'_>) -> Result<()> {
        let Some(report) = round.report else {
            return Ok(());
        };
        self.last_loss = report.loss.or(self.last_loss);
        self.last_aux = report.aux_loss.or(self.last_aux);
        for e in &report.episodes {
            self.dir.log_episode(e, &self.envs[e.context])?;
            l.returns.push(e.ret);
            if let Some(b) = &mut l.board {
                let ma = moving_average(&l.returns, self.window);
                b.episode(e, &self.envs[e.context], ma)?;
                b.camera(t, env, e.episode)?;
            }
        }
        if let Some(b) = &mut l.board {
            b.report(report);
        }
        if t.step.is_multiple_of(LOG_EVERY) {
            if let Some(b) = &mut l.board {
                b.window(t, report, self.lr, self.last_loss)?;
            }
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
            if let Some(lines) = &mut self.lines {
                lines.log(t.step, sps, ma, report.greedy);
            }
        }
        self.bar.set_position(t.step);
        Ok(())
    }
}

/// The probe as the phase's evaluator: due every `probe_every` steps and at the end. A due
/// probe flies on its own thread while training goes on, and its result is taken in before
/// anything reads it: the next probe, lastK's threshold when it is about to look at the best
/// probe, the end of the phase. So a run stops, and picks its weights, exactly as if each
/// probe had flown at its step with training waiting. A checkpoint does not wait: a run
/// resumed from one whose probe had not landed flies it again as it starts.
pub(super) struct ProbeEvaluator<'a> {
    pub probe: Probe,
    pub run: &'a RunParts<'a>,
    pub train_type: TrainType,
    pub threshold: Option<ThresholdRule>,
}

impl ProbeEvaluator<'_> {
    fn take_in(&mut self, l: &mut RunLedger) -> Result<()> {
        if let Some(m) = self
            .probe
            .settle(self.run.cfg, self.run.dir, &mut l.state)?
        {
            tracing::debug!("probe at step {}: {:.1} m", m.step, m.msf_m);
            if let Some(b) = &mut l.board {
                b.events
                    .add(m.step, "probe/msf_m", Value::Scalar(m.msf_m))?;
            }
        }
        Ok(())
    }

    /// Takes in the probe in flight, if any, and launches one on the weights at `t.step`.
    fn launch_at(&mut self, t: &Trainer, l: &mut RunLedger) -> Result<()> {
        self.take_in(l)?;
        let run = self.run;
        let h = header(run.cfg, run.spec, self.train_type, t.step);
        self.probe.launch(run.cfg, t.learner.model(), &h)
    }

    /// Probes the weights at `t.step` here and now (the start of a run, its end).
    fn probe_now(&mut self, t: &Trainer, l: &mut RunLedger) -> Result<()> {
        self.launch_at(t, l)?;
        self.take_in(l)
    }
}

impl Evaluator<RunLedger> for ProbeEvaluator<'_> {
    fn evaluate(&mut self, t: &Trainer, l: &mut RunLedger, finished: bool) -> Result<()> {
        if !self.probe.due(t.step, finished) {
            return Ok(());
        }
        if finished {
            self.probe_now(t, l)
        } else {
            self.launch_at(t, l)
        }
    }

    fn settle(&mut self, _: &Trainer, l: &mut RunLedger, report: &StepReport) -> Result<()> {
        let reads = self.threshold.is_some_and(|r| r.reads_probe(l, report));
        if reads && self.probe.pending() {
            self.take_in(l)?;
        }
        Ok(())
    }
}

/// Writes the weights and the run state; train time adds up over resumes.
pub(super) struct Saver<'a> {
    pub run: &'a RunParts<'a>,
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
        let run = self.run;
        model::save(
            t.learner.model(),
            &header(run.cfg, run.spec, self.train_type, t.step),
            &run.dir.weights(),
        )?;
        let state = &mut l.state;
        state.step = t.step;
        state.episodes = t.episodes;
        state.finished = finished;
        state.train_s = self.prior_train_s + self.started.elapsed().as_secs_f64();
        state.final_return_ma = moving_average(&l.returns, self.window);
        run.dir.save_state(state)
    }
}

/// What a phase's hooks read: the config, the network, the run directory, the library and
/// the phase's environments.
pub(super) struct RunParts<'a> {
    pub cfg: &'a Config,
    pub spec: &'a NetSpec,
    pub dir: &'a RunDir,
    pub lib: &'a Library,
    pub names: &'a [&'a str],
}

/// Every hook of a training phase, owned together so that one loop can borrow them.
pub(super) struct RunHooks<'a> {
    run: &'a RunParts<'a>,
    schedule: WorldSchedule,
    recorder: RunRecorder<'a>,
    saver: Saver<'a>,
    probe: Option<ProbeEvaluator<'a>>,
    budget: StepBudget<RunStop>,
    ctrl_c: CtrlC<RunStop>,
    threshold: Option<ThresholdRule>,
}

impl<'a> RunHooks<'a> {
    pub fn new(
        run: &'a RunParts<'a>,
        phase: &'a Phase,
        at: u64,
        prior_train_s: f64,
    ) -> Result<Self> {
        let prefix = format!("{} {}", phase.kind, phase.train_type);
        let threshold_rule = phase.threshold.map(|threshold| ThresholdRule {
            threshold,
            window: phase.return_window,
        });
        let probe = match phase.probe_every {
            0 => None,
            every => Some(ProbeEvaluator {
                probe: Probe::new(run.cfg, run.lib, run.names, every)?,
                run,
                train_type: phase.train_type,
                threshold: threshold_rule,
            }),
        };
        Ok(RunHooks {
            run,
            schedule: WorldSchedule {
                switch_every: phase.switch_every,
            },
            recorder: RunRecorder {
                lr: run.cfg.rl.lr,
                ..RunRecorder::new(
                    run.dir,
                    &phase.envs,
                    phase.return_window,
                    phase.steps,
                    prefix,
                    at,
                )
            },
            saver: Saver {
                run,
                train_type: phase.train_type,
                every: phase.checkpoint_every,
                window: phase.return_window,
                prior_train_s,
                started: Instant::now(),
            },
            probe,
            budget: StepBudget {
                steps: phase.steps,
                stop: RunStop::Budget,
            },
            ctrl_c: CtrlC {
                stop: RunStop::Interrupted,
            },
            threshold: threshold_rule,
        })
    }

    /// Before the first step: a run not yet probed is probed as it starts, and so is a run
    /// resumed at a due step whose probe had not landed when it stopped.
    pub fn start(&mut self, t: &Trainer, l: &mut RunLedger) -> Result<()> {
        if let Some(p) = &mut self.probe {
            let owed = || -> Result<bool> {
                Ok(p.probe.due(t.step, false)
                    && !self.run.dir.probes()?.iter().any(|m| m.step == t.step))
            };
            if l.state.best.is_none() || owed()? {
                p.probe_now(t, l)?;
            }
        }
        l.state.stop_reason = RunStop::Budget;
        Ok(())
    }

    pub fn phase_loop(&mut self) -> PhaseLoop<'_, SimEnv, RunLedger, RunStop> {
        let mut stops: Vec<&mut dyn StopRule<SimEnv, RunLedger, RunStop>> =
            vec![&mut self.ctrl_c, &mut self.budget];
        if let Some(t) = &mut self.threshold {
            stops.push(t);
        }
        PhaseLoop {
            driver: &mut self.schedule,
            stops,
            recorder: &mut self.recorder,
            evaluator: self
                .probe
                .as_mut()
                .map(|p| p as &mut dyn Evaluator<RunLedger>),
            checkpointer: Some(&mut self.saver),
        }
    }

    /// After the loop: a phase that ran to its end is probed a last time and its candidates
    /// confirmed; either way the weights and the state are saved.
    pub fn finish(&mut self, stop: RunStop, t: &Trainer, l: &mut RunLedger) -> Result<()> {
        self.recorder.bar.finish_and_clear();
        l.state.stop_reason = stop;
        let done = stop != RunStop::Interrupted;
        if let Some(p) = &mut self.probe {
            p.take_in(l)?;
            if done {
                p.evaluate(t, l, true)?;
                p.probe
                    .confirm(self.run.cfg, self.run.lib, self.run.dir, &mut l.state)?;
                if let (Some(b), Some(c)) = (&mut l.board, l.state.chosen) {
                    b.events
                        .add(t.step, "confirm/msf_m", Value::Scalar(c.confirm_m))?;
                }
            }
        }
        self.saver.save(t, l, done)
    }
}
