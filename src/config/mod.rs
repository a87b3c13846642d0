//! The aggregate config: every section of navrl, loaded from TOML presets with `--set
//! key=value` overrides, typed once (enums, addresses) and checked across sections.
//!
//! Each layer below the run layers owns its section type (`render::CameraConfig`,
//! `rl::RlConfig`, ...) and is handed only that; this module keeps the aggregate, loading and
//! the checks that span sections. Unknown keys are errors (`deny_unknown_fields`), so a typo
//! in a preset or an override is reported instead of silently ignored. Each key is documented
//! in `configs/*.toml`.

mod fly;
mod preset;
mod run;

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

pub use fly::FlyConfig;
pub use preset::BUILTIN_PRESETS;
pub use run::{EvalConfig, FinetuneConfig, LogConfig, MetaConfig};

use crate::env::{ActionConfig, EnvConfig, RewardConfig, SensorConfig};
use crate::model::{ModelConfig, NetSpec};
use crate::render::CameraConfig;
use crate::rl::RlConfig;
use crate::sim::{DroneConfig, LibraryConfig};
use preset::{apply_override, with_base};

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
    /// TensorBoard (defaulted, so run directories written before it load).
    #[serde(default)]
    pub log: LogConfig,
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

    /// Each section's own checks, then the ones that span sections.
    fn validate(&self) -> Result<()> {
        self.camera.validate()?;
        self.drone.validate()?;
        self.library.validate()?;
        self.actions.validate()?;
        self.reward.validate()?;
        self.sensor.validate()?;
        self.rl.validate()?;
        self.meta.validate()?;
        self.finetune.validate()?;
        let unit = |v: f32| (0.0..=1.0).contains(&v);
        let rl = &self.rl;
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
        Ok(())
    }

    /// The network this config describes: the camera's size as input, the action space's
    /// count as outputs.
    pub fn net_spec(&self) -> Result<NetSpec> {
        NetSpec::from_model(
            &self.model,
            [self.camera.height as usize, self.camera.width as usize],
            self.actions.count(),
        )
        .with_context(|| format!("model of preset {}", self.preset))
    }

    /// The sections a simulator environment is built from.
    pub fn env(&self) -> EnvConfig<'_> {
        EnvConfig::from(self)
    }
}

impl<'a> From<&'a Config> for EnvConfig<'a> {
    fn from(c: &'a Config) -> Self {
        EnvConfig {
            seed: c.seed,
            camera: &c.camera,
            drone: &c.drone,
            reward: &c.reward,
            actions: &c.actions,
            sensor: &c.sensor,
            library: &c.library,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{ActionKind, ActionVariant};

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

    #[test]
    fn typed_keys_are_parsed_at_load_with_the_key_named() {
        assert_clear_error(
            &["model.backend=flx"],
            "model.backend",
            &["model.backend=flex"],
        );
        assert_clear_error(
            &["rl.train_type=last9"],
            "rl.train_type",
            &["rl.train_type=last2"],
        );
        assert_clear_error(
            &["fly.drone=192.168.10.1"],
            "fly.drone",
            &["fly.drone=\"127.0.0.1:8889\""],
        );
        let cfg = Config::load("tiny", &["fly.drone=\"127.0.0.1:9000\"".into()]).unwrap();
        assert_eq!(
            cfg.fly.drone,
            std::net::SocketAddr::from(([127, 0, 0, 1], 9000))
        );
    }
}
