//! The flight loop of `navrl fly --tello`.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use super::dataset::{DatasetInfo, Recorder as Dataset};
use super::flight_hooks::{
    EpisodeBudget, FlightHooks, FlightLedger, FlightLog, FlightRecorder, FlightSaver, Grounded,
    Pilot, Safety,
};
use super::flights_csv::write_flights;
use super::keys::{KeySource, ScriptedKeys, TerminalKeys};
use super::policy::TelloPolicy;
use super::safety::{self, Airborne, StopReason};
use super::tello_env::TelloEnv;
use super::tui::Display;
use crate::config::Config;
use crate::durable;
use crate::env::Environment;
use crate::interrupt;
use crate::model::TrainType;
use crate::phase::Board;
use crate::phase::{Checkpointer, StepBudget};
use crate::rl::Trainer;
use crate::tello::{Command, Tello, VideoReceiver};
use crate::tfevents::EventFile;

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

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into())
}

/// Flies `args.checkpoint` on the drone `cfg.fly` names; every way out of the loop lands.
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
    durable::write_file(args.out.join("config.toml"), cfg.to_toml()?)?;
    let keys = operator_keys(args.keys)?;
    let video = VideoReceiver::start(
        ([0, 0, 0, 0], cfg.fly.video_port).into(),
        cfg.fly.drone.ip(),
    )?;
    let tello = Tello::connect(super::tello_config(&cfg.fly))?;
    let log = FlightLog::create(args.out)?;
    let battery = ready_to_fly(&tello, cfg)?;
    let [h, w] = spec.input;
    let mut env = TelloEnv::new(cfg, &tello, &video, (w as u32, h as u32))?;
    let mut trainer = Trainer::new(learner, &rl, &env, cfg.seed)?;
    trainer.learn = args.train_type.is_some();
    let info = DatasetInfo::new(w as u32, h as u32, 3);
    let dataset = Dataset::create(args.out, &info, env.observation(0))?;
    let mut air = Airborne::take_off(&tello)?;
    tracing::info!("airborne; battery {battery:?}");

    let mut ledger = FlightLedger::default();
    let mut hooks = FlightHooks {
        pilot: Pilot {
            keys,
            inject_panic_at: args.inject_panic_at,
        },
        recorder: FlightRecorder {
            tello: &tello,
            airborne_since: air.since,
            dataset,
            display: Display::new(args.out.join("live.png")),
            log,
            board: cfg
                .log
                .tensorboard
                .then(|| EventFile::fresh(args.out))
                .transpose()?
                .map(|ev| Board::new(ev, cfg.log.image_every, cfg.actions.grid as usize, 0)),
            lr: cfg.rl.lr,
        },
        safety: Safety {
            tello: &tello,
            cfg: &cfg.fly,
            airborne_since: air.since,
        },
        steps: args.max_steps.map(|steps| StepBudget {
            steps,
            stop: StopReason::StepBudget,
        }),
        episodes: args.episodes.map(EpisodeBudget),
        grounded: Grounded,
        saver: trainer.learn.then(|| FlightSaver {
            cfg,
            spec: &spec,
            train_type: tt,
            weights: args.out.join("weights.safetensors"),
        }),
    };
    let flown = catch_unwind(AssertUnwindSafe(|| {
        hooks.phase_loop().run(&mut trainer, &mut env, &mut ledger)
    }));
    let stop = stop_reason(flown, &tello);
    let FlightHooks {
        saver,
        recorder: FlightRecorder { mut log, .. },
        ..
    } = hooks;
    let landed = if stop == StopReason::Emergency {
        air.emergency();
        false
    } else {
        air.land()
    };
    tracing::info!("flight ended: {stop}; landed: {landed}");
    let _ = tello.send(Command::StreamOff);
    log.drain(&tello);
    let checkpoint = match saver {
        Some(mut saver) => {
            saver.save(&trainer, &mut ledger, true)?;
            Some(saver.weights)
        }
        None => None,
    };
    let summary = FlightSummary {
        steps: trainer.step,
        flights_m: ledger.flights_m,
        open_m: env.episode_m(),
        stop,
        landed,
        expert_steps: trainer.replay.pinned(),
        crashes: env.crashes,
        transitions: trainer.replay.len(),
        replay_digest: trainer.replay.digest(),
        checkpoint,
    };
    write_flights(args.out, &summary.flights_m, summary.open_m)?;
    Ok(summary)
}

/// Why the loop ended: its stop, or the error or panic that ended it (a lost link told apart).
fn stop_reason(flown: std::thread::Result<Result<StopReason>>, tello: &Tello) -> StopReason {
    match flown {
        Ok(Ok(stop)) => stop,
        Ok(Err(e)) if safety::is_link_lost(&e, tello) => {
            tracing::error!("{e:#}");
            StopReason::LinkLost(tello.link_age().unwrap_or_default())
        }
        Ok(Err(e)) => StopReason::Failure(format!("{e:#}")),
        Err(p) => StopReason::Failure(format!("panic: {}", panic_message(&*p))),
    }
}

/// The operator's keys: a script when given, else the terminal when there is one.
fn operator_keys(script: Option<&str>) -> Result<Box<dyn KeySource>> {
    Ok(match script {
        Some(script) => Box::new(ScriptedKeys::parse(script)?),
        None => match TerminalKeys::open() {
            Some(k) => Box::new(k),
            None => Box::new(ScriptedKeys::default()),
        },
    })
}

/// Before takeoff: the state stream heard, the battery above `fly.min_battery`, the video on.
/// Returns the battery as the drone reported it.
fn ready_to_fly(tello: &Tello, cfg: &Config) -> Result<Option<f64>> {
    wait_for_state(tello, cfg)?;
    let battery = safety::battery(tello);
    if let Some(b) = battery.filter(|&b| b < cfg.fly.min_battery as f64) {
        bail!(
            "battery {b:.0}% is below fly.min_battery {}%: not taking off",
            cfg.fly.min_battery
        );
    }
    tello
        .send(Command::StreamOn)
        .context("starting the video")?;
    Ok(battery)
}

/// The drone answers; its state stream must reach us too before it takes off.
fn wait_for_state(tello: &Tello, cfg: &Config) -> Result<()> {
    let wait = Duration::from_millis(cfg.fly.link_timeout_ms * 2);
    let t0 = Instant::now();
    while tello.state().is_none() {
        if t0.elapsed() > wait {
            bail!(
                "the drone answers but its state stream does not reach port {} (within {wait:?})",
                cfg.fly.state_port
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
