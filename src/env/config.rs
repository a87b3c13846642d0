//! The sections the environment reads: `[reward]`, `[actions]` and `[sensor]`, and
//! [`EnvConfig`], every section a [`crate::env::SimEnv`] is built from.

use anyhow::{bail, ensure, Result};
use serde::{Deserialize, Serialize};

use crate::render::CameraConfig;
use crate::sim::{DroneConfig, LibraryConfig};

/// What a simulator environment is built from: the master seed and the sections it reads.
/// The aggregate config converts into it (`From<&Config>`), so the environment never sees the
/// sections of the layers above it.
#[derive(Debug, Clone, Copy)]
pub struct EnvConfig<'a> {
    pub seed: u64,
    pub camera: &'a CameraConfig,
    pub drone: &'a DroneConfig,
    pub reward: &'a RewardConfig,
    pub actions: &'a ActionConfig,
    pub sensor: &'a SensorConfig,
    pub library: &'a LibraryConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RewardConfig {
    /// Depth is clipped here and divided by it, giving the normalised depth in [0, 1].
    pub max_depth_m: f32,
    /// Normalised C below this is a crash.
    pub crash_threshold: f32,
    /// The centre window shrinks by n = max(mean_depth_m / window_divisor_m, 1).
    pub window_divisor_m: f32,
    /// C is the mean of this fraction of the smallest depths in the centre window.
    pub low_fraction: f32,
    /// Factor on the window's top offset (below 1 moves it up).
    pub top_shift: f32,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActionConfig {
    /// "perception" (N x N grid over the image) or "tello" (forward, cw, ccw).
    pub kind: ActionKind,
    /// Grid size N of the perception action space.
    pub grid: u32,
    /// Horizontal step length of a perception action.
    pub step_m: f32,
    /// Uniform angle noise as a fraction of one cell's angle.
    pub noise_fraction: f32,
    /// "normal", "dilated" or "rotated".
    pub variant: ActionVariant,
    pub dilation: f32,
    /// Offset of the rotated variant, as a fraction of one cell, in yaw and pitch.
    pub rotation_cells: f32,
    pub tello_forward_m: f32,
    pub tello_turn_deg: f32,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ActionKind {
    Perception,
    Tello,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ActionVariant {
    Normal,
    Dilated,
    Rotated,
}

impl std::str::FromStr for ActionVariant {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "normal" => Ok(Self::Normal),
            "dilated" => Ok(Self::Dilated),
            "rotated" => Ok(Self::Rotated),
            _ => bail!("unknown action variant {s:?} (expected normal, dilated or rotated)"),
        }
    }
}

impl ActionVariant {
    /// The name used in configs, run names and tables.
    pub fn name(self) -> &'static str {
        match self {
            ActionVariant::Normal => "normal",
            ActionVariant::Dilated => "dilated",
            ActionVariant::Rotated => "rotated",
        }
    }
}

impl std::fmt::Display for ActionVariant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl RewardConfig {
    pub fn validate(&self) -> Result<()> {
        if self.max_depth_m <= 0.0 || !(0.0..=1.0).contains(&self.low_fraction) {
            bail!("reward.max_depth_m must be positive and reward.low_fraction in 0..1");
        }
        Ok(())
    }
}

impl ActionConfig {
    pub fn validate(&self) -> Result<()> {
        if self.grid == 0 {
            bail!("actions.grid must be at least 1");
        }
        Ok(())
    }

    /// Number of actions of the configured space.
    pub fn count(&self) -> usize {
        match self.kind {
            ActionKind::Perception => (self.grid * self.grid) as usize,
            ActionKind::Tello => 3,
        }
    }
}

/// The `[sensor]` section: what a real camera adds to the simulator's frames (`env::Sensor`);
/// everything off by default (the paper's clean frames).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Light level: each episode's frames are scaled by a gain in [1 - light, 1 + light].
    pub light: f32,
    /// Colour tint: each channel's gain is drawn in [1 - tint, 1 + tint] per episode.
    pub tint: f32,
    /// Exposure: a gamma drawn per episode in [1 / (1 + exposure), 1 + exposure].
    pub exposure: f32,
    /// Motion blur: each frame is blended with the drone's previous one, its weight drawn
    /// per episode in [0, blur].
    pub blur: f32,
    /// Sensor noise: Gaussian, standard deviation in 8-bit levels, per pixel and frame.
    pub noise: f32,
    /// The Tello's H.264 stream bitrate in kbit/s at 960x720 and 30 frames/s (0: no round
    /// trip); scaled to `stream_width` x `stream_height`.
    pub h264_kbps: u32,
    /// With the round trip, frames are rendered at this size (the stream's 4:3), encoded,
    /// decoded and resized to the network's input as `navrl fly` resizes the drone's frames.
    pub stream_width: u32,
    pub stream_height: u32,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            light: 0.0,
            tint: 0.0,
            exposure: 0.0,
            blur: 0.0,
            noise: 0.0,
            h264_kbps: 0,
            stream_width: 320,
            stream_height: 240,
        }
    }
}

impl SensorConfig {
    /// Whether frames pass through the sensor at all.
    pub fn active(&self) -> bool {
        self.h264_kbps > 0 || self.photometric()
    }

    /// Whether light, tint, exposure, blur or noise is on (a pass over the pixels).
    pub fn photometric(&self) -> bool {
        [self.light, self.tint, self.exposure, self.blur, self.noise]
            .iter()
            .any(|&v| v > 0.0)
    }

    /// The size frames are rendered at: the stream's with the round trip, else the input's.
    pub fn render_size(&self, input: (u32, u32)) -> (u32, u32) {
        if self.h264_kbps > 0 {
            (self.stream_width, self.stream_height)
        } else {
            input
        }
    }

    pub fn validate(&self) -> Result<()> {
        for (k, v, hi) in [
            ("light", self.light, 1.0),
            ("tint", self.tint, 1.0),
            ("exposure", self.exposure, 4.0),
            ("blur", self.blur, 0.95),
            ("noise", self.noise, 128.0),
        ] {
            ensure!(
                (0.0..=hi).contains(&v),
                "sensor.{k} = {v} is outside 0..={hi}"
            );
        }
        if self.h264_kbps > 0 {
            ensure!(
                self.stream_width >= 16
                    && self.stream_height >= 16
                    && self.stream_width.is_multiple_of(2)
                    && self.stream_height.is_multiple_of(2),
                "sensor.stream_width x stream_height = {}x{} must be even and at least 16x16 for H.264",
                self.stream_width,
                self.stream_height
            );
        }
        Ok(())
    }
}
