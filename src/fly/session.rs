//! The flight loop of `navrl fly --tello`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::dataset::{DatasetInfo, Recorder, StateRecord, StepRecord};
use super::keys::{Key, KeySource, ScriptedKeys, TerminalKeys};
use super::safety::{self, Airborne, StopReason};
use super::tello_env::TelloEnv;
use super::tui::{Display, Status};
use crate::config::Config;
use crate::env::ActionKind;
use crate::env::Environment;
use crate::model::{self, NetSpec, TrainType};
use crate::pipeline::{interrupt, training};
use crate::rl::{Learner, Trainer};
use crate::tello::{Command, Tello, VideoReceiver};

pub struct FlyArgs<'a> {
    pub checkpoint: &'a Path,
    /// Fine-tune in flight with this train type (None: fly the policy as it is).
    pub train_type: Option<TrainType>,
    pub out: &'a Path,
    pub max_steps: Option<u64>,
    /// Land after this many crashes (episodes).
    pub episodes: Option<u64>,
    /// Operator keys as a script ("step:key,..."), instead of the terminal.
    pub keys: Option<&'a str>,
    /// Fault injection for tests: panic inside the flight loop at this step.
    pub inject_panic_at: Option<u64>,
}

#[derive(Debug, Clone)]
pub struct FlightSummary {
    pub steps: u64,
    /// Safe flight of each episode that ended in a crash, metres.
    pub flights_m: Vec<f32>,
    /// Safe flight of the episode the landing cut short.
    pub open_m: f32,
    pub stop: StopReason,
    /// Whether the drone confirmed the landing.
    pub landed: bool,
    pub expert_steps: usize,
    /// Crashes the drone's replies and state showed (the operator's marks aside).
    pub crashes: usize,
    /// Transitions in the replay at the end, and their [`crate::rl::Replay::digest`] (what a
    /// replay of the recorded dataset must reproduce).
    pub transitions: usize,
    pub replay_digest: u64,
    pub checkpoint: Option<PathBuf>,
}

impl FlightSummary {
    /// Mean safe flight over the crashed episodes (the real-hallway MSF).
    pub fn msf(&self) -> Option<f32> {
        (!self.flights_m.is_empty())
            .then(|| self.flights_m.iter().sum::<f32>() / self.flights_m.len() as f32)
    }
}

struct FlightLog {
    commands: BufWriter<File>,
    states: BufWriter<File>,
}

impl FlightLog {
    fn create(out: &Path) -> Result<FlightLog> {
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

    fn drain(&mut self, tello: &Tello) {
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

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into())
}

/// Flies `args.checkpoint` on the drone `cfg.fly` names; every way out of the loop lands.
/// What flying (or fine-tuning from flights) a 3-action policy needs: the config with the
/// Tello's moves, the network's spec, the online phase's RL settings, and the learner over
/// `checkpoint`'s weights.
pub struct TelloPolicy {
    pub cfg: Config,
    pub spec: NetSpec,
    pub rl: crate::rl::RlConfig,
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
        let device = model::device_for(cfg.model.backend)?;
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

pub fn fly(cfg: &Config, args: &FlyArgs) -> Result<FlightSummary> {
    interrupt::install_for_flight();
    let tt = args.train_type.unwrap_or(TrainType::E2e);
    let TelloPolicy {
        cfg,
        spec,
        rl,
        learner,
    } = TelloPolicy::load(cfg, args.checkpoint, tt)?;
    let cfg = &cfg;
    std::fs::create_dir_all(args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    std::fs::write(args.out.join("config.toml"), cfg.to_toml()?)?;
    let mut keys: Box<dyn KeySource> = match args.keys {
        Some(script) => Box::new(ScriptedKeys::parse(script)?),
        None => match TerminalKeys::open() {
            Some(k) => Box::new(k),
            None => Box::new(ScriptedKeys::default()),
        },
    };

    let video = VideoReceiver::start(([0, 0, 0, 0], cfg.fly.video_port).into())?;
    let tello = Tello::connect(super::tello_config(&cfg.fly))?;
    let mut log = FlightLog::create(args.out)?;
    let wait = std::time::Duration::from_millis(cfg.fly.link_timeout_ms * 2);
    let t0 = std::time::Instant::now();
    while tello.state().is_none() {
        if t0.elapsed() > wait {
            bail!(
                "the drone answers but its state stream does not reach port {} (within {wait:?})",
                cfg.fly.state_port
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let battery = safety::battery(&tello);
    if let Some(b) = battery.filter(|&b| b < cfg.fly.min_battery as f64) {
        bail!(
            "battery {b:.0}% is below fly.min_battery {}%: not taking off",
            cfg.fly.min_battery
        );
    }
    tello
        .send(Command::StreamOn)
        .context("starting the video")?;
    let [h, w] = spec.input;
    let mut env = TelloEnv::new(cfg, &tello, &video, (w as u32, h as u32))?;
    let mut trainer = Trainer::new(learner, &rl, &env, cfg.seed)?;
    trainer.learn = args.train_type.is_some();
    let info = DatasetInfo::new(w as u32, h as u32, 3);
    let mut dataset = Recorder::create(args.out, &info, env.observation(0))?;
    let mut air = Airborne::take_off(&tello)?;
    tracing::info!("airborne; battery {battery:?}");
    let mut display = Display::new(args.out.join("live.png"));
    let weights = args.out.join("weights.safetensors");
    let mut flights_m: Vec<f32> = vec![];
    let (mut manual, mut last_action, mut loss) = (false, None, None);
    let stop = loop {
        log.drain(&tello);
        if let Some(r) = safety::check(&tello, &cfg.fly, air.since) {
            break r;
        }
        if args.max_steps.is_some_and(|n| trainer.step >= n) {
            break StopReason::StepBudget;
        }
        if args.episodes.is_some_and(|n| flights_m.len() as u64 >= n) {
            break StopReason::Episodes;
        }
        let step = catch_unwind(AssertUnwindSafe(|| -> Result<Option<StopReason>> {
            let mut expert = None;
            for k in keys.poll() {
                match k {
                    Key::Takeover => manual = !manual,
                    Key::Action(a) if manual => expert = Some(a),
                    Key::Action(_) => {}
                    Key::Crash => env.mark_crash(),
                    Key::Land => return Ok(Some(StopReason::Operator)),
                    Key::Emergency => return Ok(Some(StopReason::Emergency)),
                }
            }
            if manual && expert.is_none() {
                // The operator has control and has not moved: hover (the keepalive runs).
                std::thread::sleep(std::time::Duration::from_millis(30));
                return Ok(None);
            }
            if args.inject_panic_at == Some(trainer.step) {
                panic!("injected panic at step {}", trainer.step);
            }
            let report = trainer.step_with(&mut env, &[expert])?;
            if let (Some(&action), Some((step, crash))) = (report.actions.first(), env.last_step())
            {
                let rec = StepRecord {
                    step: trainer.step,
                    action,
                    expert: expert.is_some(),
                    reward: step.reward,
                    done: step.done,
                    crash,
                    distance_m: step.distance_m,
                    episode_m: step.episode_m,
                    t_s: air.since.elapsed().as_secs_f64(),
                    state: tello.state().as_ref().map(StateRecord::from),
                };
                dataset.step(&rec, env.observation(0))?;
            }
            last_action = report.actions.first().copied();
            loss = report.loss.or(loss);
            for e in &report.episodes {
                tracing::info!("crash after {:.1} m ({} steps)", e.distance_m, e.steps);
                flights_m.push(e.distance_m);
            }
            if env.grounded() {
                return Ok(Some(StopReason::Grounded));
            }
            if trainer.learn && trainer.step % cfg.fly.checkpoint_every.max(1) == 0 {
                let h = training::header(cfg, &spec, tt, trainer.step);
                model::save(trainer.learner.model(), &h, &weights)?;
            }
            Ok(None)
        }));
        match step {
            Ok(Ok(None)) => {}
            Ok(Ok(Some(r))) => break r,
            Ok(Err(e)) if safety::is_link_lost(&e, &tello) => {
                tracing::error!("{e:#}");
                break StopReason::LinkLost(tello.link_age().unwrap_or_default());
            }
            Ok(Err(e)) => break StopReason::Failure(format!("{e:#}")),
            Err(p) => break StopReason::Failure(format!("panic: {}", panic_message(&*p))),
        }
        let st = tello.state();
        display.show(
            &Status {
                mode: if manual { "operator" } else { "policy" },
                battery: st.as_ref().map(|s| s.bat),
                height_cm: st.as_ref().map(|s| s.h),
                link_age: tello.link_age(),
                step: trainer.step,
                last_action,
                q: trainer.q_values(0).to_vec(),
                episode_m: env.episode_m(),
                flights_m: flights_m.clone(),
                loss,
                pinned: trainer.replay.pinned(),
                learning: trainer.learn,
            },
            &env.frame,
        );
    };
    let landed = if stop == StopReason::Emergency {
        air.emergency();
        false
    } else {
        air.land()
    };
    tracing::info!("flight ended: {stop}; landed: {landed}");
    let _ = tello.send(Command::StreamOff);
    log.drain(&tello);
    let checkpoint = if trainer.learn {
        let h = training::header(cfg, &spec, tt, trainer.step);
        model::save(trainer.learner.model(), &h, &weights)?;
        Some(weights)
    } else {
        None
    };
    let summary = FlightSummary {
        steps: trainer.step,
        flights_m,
        open_m: env.episode_m(),
        stop,
        landed,
        expert_steps: trainer.replay.pinned(),
        crashes: env.crashes,
        transitions: trainer.replay.len(),
        replay_digest: trainer.replay.digest(),
        checkpoint,
    };
    write_flights(args.out, &summary)?;
    Ok(summary)
}

/// One line of `flights.csv`: an episode's safe flight and whether a crash ended it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightLine {
    pub safe_flight_m: f32,
    pub crashed: bool,
}

/// The episodes of `dir/flights.csv`, as [`fly`] writes them.
pub fn read_flights(dir: &Path) -> Result<Vec<FlightLine>> {
    let p = dir.join("flights.csv");
    let text =
        std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
    let mut out = vec![];
    for (k, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let parsed = match f.as_slice() {
            [_, d, by] => d.parse::<f32>().ok().map(|d| FlightLine {
                safe_flight_m: d,
                crashed: *by == "crash",
            }),
            _ => None,
        };
        out.push(parsed.with_context(|| {
            format!(
                "{}:{}: {line:?} is not episode,safe_flight_m,ended_by",
                p.display(),
                k + 1
            )
        })?);
    }
    Ok(out)
}

fn write_flights(out: &Path, s: &FlightSummary) -> Result<()> {
    let mut csv = String::from("episode,safe_flight_m,ended_by\n");
    for (i, d) in s.flights_m.iter().enumerate() {
        csv.push_str(&format!("{},{d:.2},crash\n", i + 1));
    }
    csv.push_str(&format!(
        "{},{:.2},landing\n",
        s.flights_m.len() + 1,
        s.open_m
    ));
    let p = out.join("flights.csv");
    std::fs::write(&p, csv).with_context(|| format!("cannot write {}", p.display()))
}
