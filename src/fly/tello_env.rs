//! The drone as an [`Environment`] for the same training loop as the simulator: action 0 flies
//! forward, 1 turns clockwise, 2 counter-clockwise (as `ActionSpace::Tello`); the observation
//! is the newest video frame after the move, resized to the network's input. The Tello has no
//! depth camera, so the reward is per move kind, and a crash is either one the reply and the
//! state stream show together ([`MoveOutcome::crash`]: a hit, or an error or no reply to a
//! move that ended short) or one the operator marks. A crash that stopped the motors is
//! followed by a new takeoff (`fly.retakeoff`), or ends the flight with the drone down.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use super::dataset::CrashKind;
use crate::config::Config;
use crate::env::{resize_rgb, Environment, Step};
use crate::tello::{Answer, Command, MoveOutcome, Tello, VideoFrame, VideoReceiver};

pub struct TelloEnv<'a> {
    tello: &'a Tello,
    video: &'a VideoReceiver,
    input: (u32, u32),
    obs: Vec<u8>,
    forward_cm: i32,
    turn_deg: i32,
    reward_forward: f32,
    reward_turn: f32,
    turn_after_crash: i32,
    retakeoff: bool,
    frame_timeout: Duration,
    episode_m: f32,
    crash_marked: bool,
    /// A crash stopped the motors and `fly.retakeoff` is off: the flight is over.
    grounded: bool,
    /// Crashes the drone showed (not the operator's marks).
    pub crashes: usize,
    /// The last step that completed, and what ended its episode if it ended.
    last: Option<(Step, Option<CrashKind>)>,
    /// The full-size frame behind the current observation (for the display).
    pub frame: Arc<VideoFrame>,
    /// Distance flown in this flight, all episodes.
    pub flown_m: f32,
}

impl<'a> TelloEnv<'a> {
    /// Waits for the first video frame; `input` is the network's (width, height).
    pub fn new(
        cfg: &Config,
        tello: &'a Tello,
        video: &'a VideoReceiver,
        input: (u32, u32),
    ) -> Result<Self> {
        let frame_timeout = Duration::from_millis(cfg.fly.frame_timeout_ms);
        let frame = video.wait_until(frame_timeout, |_| true).with_context(|| {
            format!(
                "no video frame on {} within {frame_timeout:?} of streamon",
                video.addr
            )
        })?;
        let forward_cm = (cfg.actions.tello_forward_m * 100.0).round() as i32;
        let turn_deg = cfg.actions.tello_turn_deg.round() as i32;
        // Checked here so that a bad config fails before takeoff, not at the first move.
        for c in [Command::Forward(forward_cm), Command::Cw(turn_deg)] {
            c.to_wire()
                .context("actions.tello_forward_m / tello_turn_deg are outside the SDK's ranges")?;
        }
        let mut env = TelloEnv {
            tello,
            video,
            input,
            obs: vec![],
            forward_cm,
            turn_deg,
            reward_forward: cfg.fly.reward_forward,
            reward_turn: cfg.fly.reward_turn,
            turn_after_crash: cfg.fly.turn_after_crash_deg,
            retakeoff: cfg.fly.retakeoff,
            frame_timeout,
            episode_m: 0.0,
            crash_marked: false,
            grounded: false,
            crashes: 0,
            last: None,
            frame: frame.clone(),
            flown_m: 0.0,
        };
        env.set_frame(frame)?;
        Ok(env)
    }

    /// The operator saw a crash coming: the next step ends the episode in the current state.
    pub fn mark_crash(&mut self) {
        self.crash_marked = true;
    }

    /// The outcome of the last step, when it completed.
    pub fn last_step(&self) -> Option<(Step, Option<CrashKind>)> {
        self.last
    }

    /// A crash left the drone on the floor and it is not to take off again.
    pub fn grounded(&self) -> bool {
        self.grounded
    }

    /// Safe flight of the episode so far.
    pub fn episode_m(&self) -> f32 {
        self.episode_m
    }

    fn set_frame(&mut self, frame: Arc<VideoFrame>) -> Result<()> {
        // The simulator's sensor resizes its stream-size frames the same way.
        self.obs = resize_rgb(&frame.rgb, (frame.width, frame.height), self.input)
            .context("resizing a video frame")?;
        self.frame = frame;
        Ok(())
    }

    /// The newest frame decoded after `t` (the move's reply).
    fn refresh(&mut self, t: Instant) -> Result<()> {
        let f = self
            .video
            .wait_until(self.frame_timeout, |f| f.decoded_at > t)
            .with_context(|| format!("no new video frame for {:?}", self.frame_timeout))?;
        self.set_frame(f)
    }

    fn crash(&mut self) -> Result<Step> {
        let episode_m = self.episode_m;
        self.episode_m = 0.0;
        let step = Step {
            reward: -1.0,
            done: true,
            crash: None,
            distance_m: 0.0,
            episode_m,
        };
        if self.tello.on_ground() == Some(true) {
            if !self.retakeoff {
                self.grounded = true;
                return Ok(step);
            }
            tracing::warn!("the crash stopped the motors: taking off again");
            let o = self
                .tello
                .fly_move(Command::Takeoff)
                .context("taking off again after a crash")?;
            if o.evidence.on_ground || matches!(o.answer, Answer::Error(_)) {
                bail!(
                    "the drone did not take off again after a crash (answered {:?})",
                    o.answer
                );
            }
        }
        if self.turn_after_crash != 0 {
            self.tello
                .send(Command::Cw(self.turn_after_crash))
                .context("turning away after a crash")?;
        }
        self.refresh(Instant::now())?;
        Ok(step)
    }

    /// Whether a move's outcome ends the episode; logs why.
    fn crashed(&mut self, o: &MoveOutcome) -> bool {
        match o.crash() {
            Some(why) => {
                tracing::warn!("crash on {}: {why}", o.cmd);
                self.crashes += 1;
                true
            }
            None => {
                if let Answer::Error(t) = &o.answer {
                    tracing::warn!("{} answered {t:?}, but the state shows it flown", o.cmd);
                }
                false
            }
        }
    }
}

impl Environment for TelloEnv<'_> {
    fn num_envs(&self) -> usize {
        1
    }

    fn num_actions(&self) -> usize {
        3
    }

    fn frame_size(&self) -> (u32, u32) {
        self.input
    }

    fn observation(&self, _i: usize) -> &[u8] {
        &self.obs
    }

    fn step(&mut self, actions: &[usize]) -> Result<Vec<Step>> {
        self.last = None;
        let (step, crash) = self.fly_step(actions)?;
        self.last = Some((step, crash));
        Ok(vec![step])
    }
}

impl TelloEnv<'_> {
    /// One move (or the operator's crash mark), its outcome and what ended the episode.
    fn fly_step(&mut self, actions: &[usize]) -> Result<(Step, Option<CrashKind>)> {
        if std::mem::take(&mut self.crash_marked) {
            return Ok((self.crash()?, Some(CrashKind::Marked)));
        }
        let (cmd, reward, metres) = match actions.first() {
            Some(0) => (
                Command::Forward(self.forward_cm),
                self.reward_forward,
                self.forward_cm as f32 / 100.0,
            ),
            Some(1) => (Command::Cw(self.turn_deg), self.reward_turn, 0.0),
            Some(2) => (Command::Ccw(self.turn_deg), self.reward_turn, 0.0),
            other => bail!("the Tello has actions 0..3, not {other:?}"),
        };
        let o = self
            .tello
            .fly_move(cmd)
            .with_context(|| format!("flying {cmd}"))?;
        if self.crashed(&o) {
            return Ok((self.crash()?, Some(CrashKind::Hit)));
        }
        self.refresh(Instant::now())?;
        self.episode_m += metres;
        self.flown_m += metres;
        let step = Step {
            reward,
            done: false,
            crash: None,
            distance_m: metres,
            episode_m: self.episode_m,
        };
        Ok((step, None))
    }
}
