//! Off-screen cameras: RGB and metric (planar) depth images of a world from drone poses.
//!
//! Two renderers draw the same images: [`GpuRenderer`] (wgpu, lavapipe without a GPU) and
//! [`CpuRenderer`] (a ray caster over the same boxes), the fallback and the test oracle.

mod camera;
mod config;
mod cpu;
mod gpu;
mod image_out;

use std::sync::Arc;

use anyhow::Result;

pub use camera::{face_uv, shade, Basis, Camera};
pub use config::{CameraConfig, RendererKind};
pub use cpu::CpuRenderer;
pub use gpu::GpuRenderer;
pub use image_out::{depth_to_rgb, save_depth_png, save_rgb_png, top_down_map};

use crate::sim::{DronePose, TextureSet, World};

/// One camera image: RGB (3 bytes per pixel, row 0 at the top) and planar depth in metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    pub depth: Vec<f32>,
}

/// A world uploaded to a renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneId(pub usize);

pub trait Renderer: Send {
    /// Makes a world drawable; the returned id names it in `render`.
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId>;
    /// Draws one view per pose of the same scene, in one batch; `out` is resized to the batch.
    fn render(&mut self, scene: SceneId, poses: &[DronePose], out: &mut Vec<Frame>) -> Result<()>;
    fn camera(&self) -> Camera;
    fn name(&self) -> String;
}

/// The renderer a config asks for; "auto" falls back to the CPU when no adapter exists.
pub fn make_renderer(cfg: &CameraConfig, textures: Arc<TextureSet>) -> Result<Box<dyn Renderer>> {
    let cam = Camera::from_config(cfg);
    match cfg.renderer {
        RendererKind::Cpu => Ok(Box::new(CpuRenderer::new(cam, textures))),
        RendererKind::Gpu => Ok(Box::new(GpuRenderer::new(cam, textures)?)),
        RendererKind::Auto => match GpuRenderer::new(cam, textures.clone()) {
            Ok(r) => Ok(Box::new(r)),
            Err(e) => {
                tracing::warn!("GPU renderer unavailable, using the CPU ray caster: {e:#}");
                Ok(Box::new(CpuRenderer::new(cam, textures)))
            }
        },
    }
}
