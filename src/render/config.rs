//! The `[camera]` section: what the renderers draw and which of them does.

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    pub width: u32,
    pub height: u32,
    pub fov_h_deg: f32,
    pub fov_v_deg: f32,
    pub near_m: f32,
    pub far_m: f32,
    /// Which renderer draws the camera: "gpu" (wgpu), "cpu" (the column renderer), "raycast"
    /// (the per-pixel oracle) or "auto" (gpu on a hardware adapter, else cpu).
    pub renderer: RendererKind,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RendererKind {
    Auto,
    Gpu,
    Cpu,
    Raycast,
}

impl RendererKind {
    /// The name a config gives it.
    pub fn name(self) -> &'static str {
        match self {
            RendererKind::Auto => "auto",
            RendererKind::Gpu => "gpu",
            RendererKind::Cpu => "cpu",
            RendererKind::Raycast => "raycast",
        }
    }
}

impl CameraConfig {
    pub fn validate(&self) -> Result<()> {
        if self.width < 8 || self.height < 8 {
            bail!("camera.width and camera.height must be at least 8");
        }
        for (k, v) in [
            ("camera.fov_h_deg", self.fov_h_deg),
            ("camera.fov_v_deg", self.fov_v_deg),
        ] {
            if !(1.0..179.0).contains(&v) {
                bail!("{k} = {v} must lie in 1..179 degrees");
            }
        }
        if !(self.near_m > 0.0 && self.far_m > self.near_m) {
            bail!("camera.near_m must be positive and below camera.far_m");
        }
        Ok(())
    }
}
