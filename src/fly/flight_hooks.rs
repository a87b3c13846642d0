//! A flight's hooks on the phase loop: the pilot (operator keys, hover while the operator
//! holds the drone), the safety checks and budgets as stop rules, the recorder (dataset, logs,
//! the status board) and the checkpointer of weights learnt in flight.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use super::dataset::{Recorder as Dataset, StateRecord, StepRecord};
use super::keys::{Key, KeySource};
use super::safety::{self, StopReason};
use super::tello_env::TelloEnv;
use super::tui::{Display, Status};
use crate::config::{Config, FlyConfig};
use crate::env::Environment;
use crate::model::{self, NetSpec, TrainType};
use crate::phase::{
    Board, Checkpointer, Driver, Next, PhaseLoop, Recorder, Round, StepBudget, StopRule,
};
use crate::rl::{StepReport, Trainer};
use crate::store;
use crate::tello::Tello;
use crate::tfevents::Value;

/// What a flight's hooks share.
#[derive(Default)]
pub(super) struct FlightLedger {
    /// Safe flight of each episode a crash ended.
    pub flights_m: Vec<f32>,
    /// The operator holds the controls.
    pub manual: bool,
    pub last_action: Option<usize>,
    pub loss: Option<f32>,
}

type Env<'a> = TelloEnv<'a>;

/// The operator's keys, read before every step.
pub(super) struct Pilot {
    pub keys: Box<dyn KeySource>,
    /// Fault injection for tests: panic inside the flight loop at this step.
    pub inject_panic_at: Option<u64>,
}

impl Driver<Env<'_>, FlightLedger, StopReason> for Pilot {
    fn next(
        &mut self,
        t: &mut Trainer,
        env: &mut Env<'_>,
        l: &mut FlightLedger,
    ) -> Result<Next<StopReason>> {
        let mut expert = None;
        for k in self.keys.poll() {
            match k {
                Key::Takeover => l.manual = !l.manual,
                Key::Action(a) if l.manual => expert = Some(a),
                Key::Action(_) => {}
                Key::Crash => env.mark_crash(),
                Key::Land => return Ok(Next::Stop(StopReason::Operator)),
                Key::Emergency => return Ok(Next::Stop(StopReason::Emergency)),
            }
        }
        if l.manual && expert.is_none() {
            // The operator has control and has not moved: hover (the keepalive runs).
            std::thread::sleep(Duration::from_millis(30));
            return Ok(Next::Wait);
        }
        if self.inject_panic_at == Some(t.step) {
            panic!("injected panic at step {}", t.step);
        }
        Ok(Next::Step(vec![expert]))
    }
}

/// Ctrl-C, the link, the battery and the flight time, before every step.
pub(super) struct Safety<'a> {
    pub tello: &'a Tello,
    pub cfg: &'a FlyConfig,
    pub airborne_since: Instant,
}

impl StopRule<Env<'_>, FlightLedger, StopReason> for Safety<'_> {
    fn before(&mut self, _: &Trainer, _: &Env<'_>, _: &FlightLedger) -> Option<StopReason> {
        safety::check(self.tello, self.cfg, self.airborne_since)
    }
}

/// Lands after this many crashes.
pub(super) struct EpisodeBudget(pub u64);

impl StopRule<Env<'_>, FlightLedger, StopReason> for EpisodeBudget {
    fn before(&mut self, _: &Trainer, _: &Env<'_>, l: &FlightLedger) -> Option<StopReason> {
        (l.flights_m.len() as u64 >= self.0).then_some(StopReason::Episodes)
    }
}

/// A crash stopped the motors and the drone stays down (`fly.retakeoff = false`).
pub(super) struct Grounded;

impl StopRule<Env<'_>, FlightLedger, StopReason> for Grounded {
    fn after(
        &mut self,
        _: &Trainer,
        env: &Env<'_>,
        _: &FlightLedger,
        _: &StepReport,
    ) -> Option<StopReason> {
        env.grounded().then_some(StopReason::Grounded)
    }
}

/// The drone's command and state logs, stamped by the client.
pub(super) struct FlightLog {
    commands: BufWriter<File>,
    states: BufWriter<File>,
}

impl FlightLog {
    pub fn create(out: &Path) -> Result<FlightLog> {
        let open = |name: &str| -> Result<BufWriter<File>> {
            let p = out.join(name);
            Ok(BufWriter::new(File::create(&p).with_context(|| {
                format!("cannot write {}", p.display())
            })?))
        };
        Ok(FlightLog {
            commands: open("commands.log")?,
            states: open("state.log")?,
        })
    }

    pub fn drain(&mut self, tello: &Tello) {
        let (cmds, states) = tello.take_log();
        for l in cmds {
            let _ = writeln!(self.commands, "{l}");
        }
        for l in states {
            let _ = writeln!(self.states, "{l}");
        }
        let _ = self.commands.flush();
        let _ = self.states.flush();
    }
}

/// Steps of a flight's TensorBoard window (a flight's steps take a second each).
const FLIGHT_WINDOW: u64 = 10;

/// Every step into the dataset, every crash into the tally, every round onto the board.
pub(super) struct FlightRecorder<'a> {
    pub tello: &'a Tello,
    pub airborne_since: Instant,
    pub dataset: Dataset,
    pub display: Display,
    pub log: FlightLog,
    /// TensorBoard (`log.tensorboard`): the flight's episodes, battery and link age.
    pub board: Option<Board>,
    pub lr: f64,
}

impl FlightRecorder<'_> {
    fn step(
        &mut self,
        t: &Trainer,
        env: &Env<'_>,
        l: &mut FlightLedger,
        expert: bool,
        report: &StepReport,
    ) -> Result<()> {
        if let (Some(&action), Some((step, crash))) = (report.actions.first(), env.last_step()) {
            let rec = StepRecord {
                step: t.step,
                action,
                expert,
                reward: step.reward,
                done: step.done,
                crash,
                distance_m: step.distance_m,
                episode_m: step.episode_m,
                t_s: self.airborne_since.elapsed().as_secs_f64(),
                state: self.tello.state().as_ref().map(StateRecord::from),
            };
            self.dataset.step(&rec, env.observation(0))?;
        }
        l.last_action = report.actions.first().copied();
        l.loss = report.loss.or(l.loss);
        for e in &report.episodes {
            tracing::info!("crash after {:.1} m ({} steps)", e.distance_m, e.steps);
            l.flights_m.push(e.distance_m);
            if let Some(b) = &mut self.board {
                b.episode(e, "tello", None)?;
                b.camera(t, env, e.episode)?;
            }
        }
        if let Some(b) = &mut self.board {
            b.report(report);
            if let Some(s) = self.tello.state() {
                b.events
                    .add(t.step, "flight/battery", Value::Scalar(s.bat as f32))?;
                b.events
                    .add(t.step, "flight/height_cm", Value::Scalar(s.h as f32))?;
            }
            if let Some(age) = self.tello.link_age() {
                let age = age.as_secs_f32();
                b.events
                    .add(t.step, "flight/link_age_s", Value::Scalar(age))?;
            }
            if t.step.is_multiple_of(FLIGHT_WINDOW) {
                b.window(t, report, self.lr, l.loss)?;
            }
        }
        Ok(())
    }
}

impl Recorder<Env<'_>, FlightLedger> for FlightRecorder<'_> {
    fn record(
        &mut self,
        t: &Trainer,
        env: &Env<'_>,
        l: &mut FlightLedger,
        round: Round<'_>,
    ) -> Result<()> {
        if let Some(report) = round.report {
            let expert = round.expert.first().copied().flatten().is_some();
            self.step(t, env, l, expert, report)?;
        }
        self.log.drain(self.tello);
        let st = self.tello.state();
        self.display.show(
            &Status {
                mode: if l.manual { "operator" } else { "policy" },
                battery: st.as_ref().map(|s| s.bat),
                height_cm: st.as_ref().map(|s| s.h),
                link_age: self.tello.link_age(),
                step: t.step,
                last_action: l.last_action,
                q: t.q_values(0).to_vec(),
                episode_m: env.episode_m(),
                flights_m: l.flights_m.clone(),
                loss: l.loss,
                pinned: t.replay.pinned(),
                learning: t.learn,
            },
            &env.frame,
        );
        Ok(())
    }
}

/// The weights learnt in flight, every `fly.checkpoint_every` steps and at the end.
pub(super) struct FlightSaver<'a> {
    pub cfg: &'a Config,
    pub spec: &'a NetSpec,
    pub train_type: TrainType,
    pub weights: PathBuf,
}

impl Checkpointer<FlightLedger> for FlightSaver<'_> {
    fn every(&self) -> u64 {
        self.cfg.fly.checkpoint_every
    }

    fn save(&mut self, t: &Trainer, _: &mut FlightLedger, _finished: bool) -> Result<()> {
        let h = store::header(self.cfg, self.spec, self.train_type, t.step);
        model::save(t.learner.model(), &h, &self.weights)
    }
}

/// Every hook of a flight, owned together so that one loop can borrow them.
pub(super) struct FlightHooks<'a> {
    pub pilot: Pilot,
    pub recorder: FlightRecorder<'a>,
    pub safety: Safety<'a>,
    pub steps: Option<StepBudget<StopReason>>,
    pub episodes: Option<EpisodeBudget>,
    pub grounded: Grounded,
    /// Present when the flight learns.
    pub saver: Option<FlightSaver<'a>>,
}

impl FlightHooks<'_> {
    pub fn phase_loop<'e>(&mut self) -> PhaseLoop<'_, Env<'e>, FlightLedger, StopReason> {
        let mut stops: Vec<&mut dyn StopRule<Env<'e>, FlightLedger, StopReason>> =
            vec![&mut self.safety];
        if let Some(s) = &mut self.steps {
            stops.push(s);
        }
        if let Some(e) = &mut self.episodes {
            stops.push(e);
        }
        stops.push(&mut self.grounded);
        PhaseLoop {
            driver: &mut self.pilot,
            stops,
            recorder: &mut self.recorder,
            evaluator: None,
            checkpointer: self
                .saver
                .as_mut()
                .map(|s| s as &mut dyn Checkpointer<FlightLedger>),
        }
    }
}
