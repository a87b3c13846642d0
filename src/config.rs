//! Every tunable of navrl, loaded from TOML presets with `--set key=value` overrides.
//!
//! Unknown keys are errors (`deny_unknown_fields`), so a typo in a preset or an override is
//! reported instead of silently ignored. Each key is documented in `configs/*.toml`.

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};

/// Presets compiled into the binary, so `navrl` works from any directory.
pub const BUILTIN_PRESETS: &[(&str, &str)] = &[
    ("paper", include_str!("../configs/paper.toml")),
    ("cpu", include_str!("../configs/cpu.toml")),
    ("tiny", include_str!("../configs/tiny.toml")),
    ("tello", include_str!("../configs/tello.toml")),
];

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Name of the preset (informational, written into checkpoints).
    pub preset: String,
    /// Master seed: environments, exploration and initialisation derive from it.
    pub seed: u64,
    pub camera: CameraConfig,
    pub drone: DroneConfig,
    pub reward: RewardConfig,
    pub actions: ActionConfig,
    pub model: ModelConfig,
    pub rl: RlConfig,
    pub meta: MetaConfig,
    pub finetune: FinetuneConfig,
    pub eval: EvalConfig,
    #[serde(default)]
    pub library: LibraryConfig,
    #[serde(default)]
    pub fly: FlyConfig,
    /// What a real camera adds to the simulator's frames (off: the paper's clean frames).
    #[serde(default)]
    pub sensor: SensorConfig,
}

/// Flying a policy on a DJI Tello (`navrl fly --tello`). The moves are `actions.tello_*`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FlyConfig {
    /// The drone's command address (the real Tello: 192.168.10.1:8889).
    pub drone: String,
    /// Local ports where the drone sends its state and its H.264 video.
    pub state_port: u16,
    pub video_port: u16,
    /// Reply timeouts: queries and mode commands, and moves (which take time to fly).
    pub reply_timeout_ms: u64,
    pub move_timeout_ms: u64,
    /// Tries of a command whose reply was lost (a move is resent only if it did not happen).
    pub retries: u32,
    /// No state sample for this long: the link is lost and the flight ends.
    pub link_timeout_ms: u64,
    /// No new camera frame for this long after a move: the flight ends.
    pub frame_timeout_ms: u64,
    /// Land below this battery percentage (and refuse to take off).
    pub min_battery: u32,
    /// Land after this many seconds in the air.
    pub max_flight_s: u64,
    /// Reward of a forward move and of a turn; a crash (real or marked) is -1.
    pub reward_forward: f32,
    pub reward_turn: f32,
    /// After a crash the drone turns this far (degrees, clockwise) and flies on.
    pub turn_after_crash_deg: i32,
    /// After a crash that stopped the motors: take off again (or end the flight, drone down).
    /// Defaulted so that run directories written before the key existed still load.
    #[serde(default = "default_retakeoff")]
    pub retakeoff: bool,
    /// While fine-tuning: write the weights every this many steps (and at the end).
    pub checkpoint_every: u64,
}

fn default_retakeoff() -> bool {
    true
}

impl Default for FlyConfig {
    fn default() -> Self {
        FlyConfig {
            drone: "192.168.10.1:8889".into(),
            state_port: 8890,
            video_port: 11111,
            reply_timeout_ms: 1500,
            move_timeout_ms: 8000,
            retries: 3,
            link_timeout_ms: 1500,
            frame_timeout_ms: 3000,
            min_battery: 20,
            max_flight_s: 420,
            reward_forward: 1.0,
            reward_turn: 0.0,
            turn_after_crash_deg: 180,
            retakeoff: true,
            checkpoint_every: 25,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MetaConfig {
    /// Meta environments to train on, visited in turn (empty = every meta environment).
    pub envs: Vec<String>,
    /// Environment steps of the offline phase.
    pub steps: u64,
    /// Switch to the next environment every this many steps (m of Algorithm 1).
    pub switch_every: u64,
    /// Drones flying at once in each environment (rendered in one batch).
    pub drones: usize,
    /// Write a checkpoint every this many steps (and at the end and on Ctrl-C).
    pub checkpoint_every: u64,
    /// Weight of the auxiliary depth loss: a linear head on the flattened convolutions
    /// predicts the depth map over the action grid beside the Q-loss (0: off, the paper).
    #[serde(default)]
    pub aux_depth: f32,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FinetuneConfig {
    /// Step budget of the online phase for lastK.
    pub steps: u64,
    /// Step budget of e2e, the run whose return sets lastK's threshold (the paper: 150,000
    /// against lastK's 300,000); absent (run directories written before the key): `steps`.
    #[serde(default)]
    pub e2e_steps: Option<u64>,
    /// Stop once the moving-average return over this many episodes reaches the e2e return.
    pub return_window: usize,
    /// Drones flying at once.
    pub drones: usize,
    pub checkpoint_every: u64,
    /// Exploration of the online phase, which starts from trained weights: random steps
    /// before training, and the step at which the greedy probability saturates.
    pub wait_before_train: u64,
    pub epsilon_saturation: u64,
    /// Greedy probability the online phase starts at (it acts on the meta policy at once).
    #[serde(default)]
    pub greedy_start: f32,
    /// lastK trains every this many steps (e2e keeps `rl.train_every`); absent: `rl.train_every`.
    #[serde(default)]
    pub lastk_train_every: Option<u64>,
    /// Every this many steps the weights fly greedily from `probe_starts` validation poses
    /// (never MSF starts), and the best of them are the run's policy; 0 or absent: the last
    /// step's weights, as in the paper.
    #[serde(default)]
    pub probe_every: u64,
    /// lastK stops only once its best probe also reaches e2e's best probe (both must probe).
    #[serde(default)]
    pub threshold_probe: bool,
    #[serde(default = "default_probe_starts")]
    pub probe_starts: usize,
    /// A probe flight stops here (it ranks weights; it does not measure how far they fly).
    #[serde(default = "default_probe_max_m")]
    pub probe_max_m: f32,
    /// At the end, the `confirm_top` best probed weights fly again from `confirm_starts` other
    /// validation poses, and the best of that flight is the run's policy: the maximum of many
    /// noisy probes overrates its winner. 0 or 1 (or absent): the best probe is the policy.
    #[serde(default)]
    pub confirm_top: usize,
    #[serde(default)]
    pub confirm_starts: usize,
}

fn default_probe_starts() -> usize {
    16
}

fn default_probe_max_m() -> f32 {
    30.0
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Start poses per environment for Mean Safe Flight (the listed ones, then seeded extras).
    pub starts: usize,
    /// A flight that reaches this distance is stopped and reported as capped.
    pub max_distance_m: f32,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Convolutions in order: [out_channels, kernel, stride, padding].
    pub conv: Vec<[usize; 4]>,
    /// 1-based indices of the convolutions followed by a 3x3 stride-2 max-pool.
    pub pool_after: Vec<usize>,
    /// Widths of fc6..fc9 in each stream.
    pub fc: [usize; 4],
    /// "flex" (pure-Rust CPU), "tch" (libtorch; feature tch) or "cuda" (feature cuda).
    pub backend: String,
    /// Optional safetensors file of convolution weights loaded over the random initialisation.
    #[serde(default)]
    pub conv_weights: Option<PathBuf>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RlConfig {
    /// "e2e" or "lastK" (K = 1..5): which layers train.
    pub train_type: String,
    /// lastK: cache the frozen trunk's output with each frame and train only the head.
    pub cache_frozen: bool,
    pub gamma: f32,
    pub lr: f64,
    pub adam_beta1: f32,
    pub adam_beta2: f32,
    pub batch: usize,
    /// Replay capacity in transitions.
    pub buffer: usize,
    pub train_every: u64,
    /// Steps of purely random flight before training starts.
    pub wait_before_train: u64,
    /// The target network is copied from the online one every this many steps.
    pub target_every: u64,
    /// "exponential" (the original's) or "linear".
    pub epsilon_schedule: EpsilonKind,
    /// Step at which the exponential schedule saturates (or the linear one ends).
    pub epsilon_saturation: u64,
    /// Highest probability of the greedy action.
    pub greedy_max: f32,
    /// Greedy probability at the start of the schedule (also before `wait_before_train`);
    /// 0 is the original: purely random flight first.
    #[serde(default)]
    pub greedy_start: f32,
    pub per_alpha: f32,
    /// Importance-sampling exponent at the start; annealed linearly to 1 over `per_beta_steps`.
    pub per_beta0: f32,
    pub per_beta_steps: u64,
    pub per_eps: f32,
    /// Clip the TD error to [-td_clip, td_clip] before the Huber loss (0 = no clipping).
    pub td_clip: f32,
    pub huber_delta: f32,
    /// "mean" or "sum" of the weighted per-sample losses ("sum" as in the original).
    pub reduction: Reduction,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum EpsilonKind {
    Exponential,
    Linear,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Reduction {
    Mean,
    Sum,
}

impl ActionConfig {
    /// Number of actions of the configured space.
    pub fn count(&self) -> usize {
        match self.kind {
            ActionKind::Perception => (self.grid * self.grid) as usize,
            ActionKind::Tello => 3,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    pub width: u32,
    pub height: u32,
    pub fov_h_deg: f32,
    pub fov_v_deg: f32,
    pub near_m: f32,
    pub far_m: f32,
    /// Which renderer draws the camera: "gpu" (wgpu), "cpu" (ray caster) or "auto".
    pub renderer: RendererKind,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RendererKind {
    Auto,
    Gpu,
    Cpu,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DroneConfig {
    pub radius_m: f32,
    /// Flight altitude used for start poses that give none.
    pub altitude_m: f32,
    /// A translating move shorter than this counts as stuck (a collision).
    pub stuck_m: f32,
    /// Extra start poses per environment that training episodes reset to, drawn in free cells
    /// and never an MSF start (0: the listed starts only, as the original; the default keeps
    /// run directories written before the key existed loadable).
    #[serde(default)]
    pub train_starts: usize,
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

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LibraryConfig {
    /// Extra folders of environment files; a file there replaces a built-in one of the same name.
    #[serde(default)]
    pub env_dirs: Vec<PathBuf>,
    /// Replaces every test environment's `unseen_fraction` (1.0: walls only from the texture
    /// families meta training never saw); absent: as each file says.
    #[serde(default)]
    pub unseen_fraction: Option<f32>,
    /// Domain randomisation of textures: every meta world is also built with this many
    /// re-drawn texture layouts (pool textures only), and each episode sees one of them.
    #[serde(default)]
    pub texture_variants: usize,
}

/// A preset with `base = "NAME"` is that built-in preset with its own keys laid over it, so a
/// variant names only what differs.
fn with_base(mut table: toml::Table, depth: usize) -> Result<toml::Table> {
    let Some(base) = table.remove("base") else {
        return Ok(table);
    };
    let name = base
        .as_str()
        .with_context(|| format!("base = {base} is not a preset name"))?;
    if depth > 4 {
        bail!("base presets nest too deep (at {name:?})");
    }
    let text = BUILTIN_PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .with_context(|| format!("base = {name:?} is not a built-in preset"))?;
    let mut merged = with_base(toml::from_str(text)?, depth + 1)?;
    for (k, v) in table {
        match (merged.get_mut(&k), v) {
            (Some(toml::Value::Table(into)), toml::Value::Table(over)) => into.extend(over),
            (_, v) => {
                merged.insert(k, v);
            }
        }
    }
    Ok(merged)
}

impl Config {
    /// Loads a preset by name ("cpu") or by path ("configs/cpu.toml"), then applies overrides.
    pub fn load(preset_or_path: &str, overrides: &[String]) -> Result<Self> {
        let (origin, text) = match BUILTIN_PRESETS.iter().find(|(n, _)| *n == preset_or_path) {
            Some((name, text)) => (format!("built-in preset {name}"), text.to_string()),
            None => {
                let path = Path::new(preset_or_path);
                let text = std::fs::read_to_string(path).with_context(|| {
                    let names: Vec<_> = BUILTIN_PRESETS.iter().map(|(n, _)| *n).collect();
                    format!(
                        "cannot read config {} (built-in presets: {})",
                        path.display(),
                        names.join(", ")
                    )
                })?;
                (path.display().to_string(), text)
            }
        };
        Self::from_toml(&text, overrides).with_context(|| format!("in config {origin}"))
    }

    pub fn from_toml(text: &str, overrides: &[String]) -> Result<Self> {
        let mut value = with_base(toml::from_str(text)?, 0)?;
        for o in overrides {
            apply_override(&mut value, o)?;
        }
        let cfg: Config = Config::deserialize(value)?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string_pretty(self)?)
    }

    fn validate(&self) -> Result<()> {
        self.sensor.validate()?;
        if let Some(f) = self.library.unseen_fraction {
            if !(0.0..=1.0).contains(&f) {
                bail!("library.unseen_fraction = {f} must lie in 0..=1");
            }
        }
        let c = &self.camera;
        if c.width < 8 || c.height < 8 {
            bail!("camera.width and camera.height must be at least 8");
        }
        for (k, v) in [
            ("camera.fov_h_deg", c.fov_h_deg),
            ("camera.fov_v_deg", c.fov_v_deg),
        ] {
            if !(1.0..179.0).contains(&v) {
                bail!("{k} = {v} must lie in 1..179 degrees");
            }
        }
        if !(c.near_m > 0.0 && c.far_m > c.near_m) {
            bail!("camera.near_m must be positive and below camera.far_m");
        }
        if self.actions.grid == 0 {
            bail!("actions.grid must be at least 1");
        }
        if self.reward.max_depth_m <= 0.0 || !(0.0..=1.0).contains(&self.reward.low_fraction) {
            bail!("reward.max_depth_m must be positive and reward.low_fraction in 0..1");
        }
        let rl = &self.rl;
        if rl.batch == 0 || rl.buffer < rl.batch || rl.train_every == 0 || rl.target_every == 0 {
            bail!("rl.batch, rl.train_every and rl.target_every must be positive and rl.buffer >= rl.batch");
        }
        if self.finetune.lastk_train_every == Some(0) {
            bail!("finetune.lastk_train_every must be positive");
        }
        let f = &self.finetune;
        if f.probe_every > 0 && (f.probe_starts == 0 || f.probe_max_m <= 0.0) {
            bail!("finetune.probe_starts and finetune.probe_max_m must be positive when probe_every is set");
        }
        if f.threshold_probe && f.probe_every == 0 {
            bail!("finetune.threshold_probe needs probes: set finetune.probe_every > 0");
        }
        if f.probe_every > 0 && f.confirm_top > 1 && f.confirm_starts == 0 {
            bail!("finetune.confirm_top needs poses to fly the candidates from: set finetune.confirm_starts > 0 (or confirm_top = 0)");
        }
        let unit = |v: f32| (0.0..=1.0).contains(&v);
        if ![
            rl.gamma,
            rl.greedy_max,
            rl.greedy_start,
            self.finetune.greedy_start,
        ]
        .into_iter()
        .all(unit)
        {
            bail!("rl.gamma, rl.greedy_max, rl.greedy_start and finetune.greedy_start must lie in 0..1");
        }
        if self.drone.radius_m <= 0.0 {
            bail!("drone.radius_m must be positive");
        }
        if !(self.meta.aux_depth >= 0.0 && self.meta.aux_depth.is_finite()) {
            bail!("meta.aux_depth must be 0 (off) or a positive weight");
        }
        Ok(())
    }
}

/// `a.b.c=value`: the value is parsed as TOML (a number, bool, array, quoted string), and a bare
/// word is taken as a string, so `--set actions.variant=rotated` works without quotes.
fn apply_override(root: &mut toml::Table, spec: &str) -> Result<()> {
    let (key, raw) = spec
        .split_once('=')
        .with_context(|| format!("override {spec:?} is not of the form key=value"))?;
    let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.trim().split('.').collect();
    let (last, path) = parts.split_last().context("empty override key")?;
    let mut table = root;
    for p in path {
        table = table
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .with_context(|| format!("override {key}: {p} is not a table"))?;
    }
    table.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_presets_load() {
        for (name, _) in BUILTIN_PRESETS {
            let cfg = Config::load(name, &[]).unwrap();
            assert_eq!(&cfg.preset, name);
        }
    }

    #[test]
    fn a_preset_with_a_base_is_its_base_with_its_own_keys_over_it() {
        let (cpu, tello) = (
            Config::load("cpu", &[]).unwrap(),
            Config::load("tello", &[]).unwrap(),
        );
        assert_eq!(tello.actions.kind, ActionKind::Tello);
        assert!(tello.sensor.active() && !cpu.sensor.active());
        assert_eq!(
            (tello.camera.fov_h_deg, tello.camera.width),
            (55.0, cpu.camera.width)
        );
        assert_eq!(
            (&tello.rl, &tello.meta),
            (&cpu.rl, &cpu.meta),
            "the rest is cpu's"
        );
        let err = Config::from_toml("base = \"nope\"", &[]).unwrap_err();
        assert!(format!("{err:#}").contains("nope"), "{err:#}");
        let err = Config::from_toml("base = \"cpu\"\n[camera]\nwidht = 3", &[]).unwrap_err();
        assert!(format!("{err:#}").contains("widht"), "{err:#}");
    }

    #[test]
    fn override_applies_and_unknown_key_fails() {
        let cfg =
            Config::load("tiny", &["actions.variant=rotated".into(), "seed=9".into()]).unwrap();
        assert_eq!(cfg.actions.variant, ActionVariant::Rotated);
        assert_eq!(cfg.seed, 9);
        let err = Config::load("tiny", &["camera.widht=3".into()]).unwrap_err();
        assert!(format!("{err:#}").contains("widht"), "{err:#}");
    }

    /// `bad` fails with an error naming `needle`, and `good` (the fix) loads.
    fn assert_clear_error(bad: &[&str], needle: &str, good: &[&str]) {
        let o = |k: &[&str]| k.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let err = Config::load("tiny", &o(bad)).unwrap_err();
        assert!(format!("{err:#}").contains(needle), "{err:#}");
        assert!(Config::load("tiny", &o(good)).is_ok());
    }

    #[test]
    fn a_probe_threshold_without_probes_is_a_clear_error() {
        let t = "finetune.threshold_probe=true";
        assert_clear_error(
            &["finetune.probe_every=0", t],
            "probe_every",
            &["finetune.probe_every=10", t],
        );
    }

    #[test]
    fn confirming_without_poses_is_a_clear_error() {
        let k = "finetune.confirm_top=3";
        assert_clear_error(
            &["finetune.confirm_starts=0", k],
            "confirm_starts",
            &["finetune.confirm_starts=4", k],
        );
    }

    #[test]
    fn a_negative_depth_weight_is_a_clear_error() {
        assert_clear_error(
            &["meta.aux_depth=-1.0"],
            "meta.aux_depth",
            &["meta.aux_depth=2.5"],
        );
    }
}
