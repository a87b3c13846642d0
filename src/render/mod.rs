//! Off-screen cameras: RGB and metric (planar) depth images of a world from drone poses.
//!
//! Four renderers draw the same images: [`GpuRenderer`] (wgpu, for real GPUs: batches of
//! views per submit), [`ColumnRenderer`] (one ray per image column through the plan grid, for
//! CPUs and worlds of boxes), [`MeshColumns`] (the same walk, each polygon cut by a column's
//! plane, for CPUs and worlds with meshes; [`CpuRenderer`] picks between the two per world) and
//! [`RayCaster`] (one ray per pixel through every box and triangle), the test oracle.
//! [`Choice`] picks one for `camera.renderer = "auto"`.
//!
//! One camera for all (`camera.rs`, `shader.wgsl`): level on the drone's heading, horizontal
//! and vertical field of view set apart, nearest texels by world-space UV, Lambert plus
//! ambient light, back faces culled (box faces wind counter-clockwise from outside). Mesh
//! triangles are seen from both sides and lit on the camera's (wgpu draws each once per
//! winding); a part's material colour multiplies its texels, a part with its own image
//! (`Tri::image`) is drawn at its texture coordinates, and a part with vertex normals
//! (`Tri::smooth`) is lit by them, interpolated by `triangles::shading_normal`'s rule in every
//! renderer. wgpu holds the pool's textures in one texture array and every scene's own images
//! in a second. Depth is
//! planar, along the view axis: wgpu copies the z-buffer out and un-projects it on Vulkan, and
//! writes it as f32 bits into an integer target on GL, which cannot copy depth out. The column
//! renderer's pictures are the ray caster's bit for bit; wgpu's differ at triangle edges.

mod block_flush;
mod camera;
mod column;
mod config;
mod cpu;
mod gpu;
mod image_out;
mod mesh_columns;
mod plan_grid;
mod raycast;
mod triangles;

use std::sync::Arc;

use anyhow::{bail, Result};

pub use camera::{face_uv, shade, Basis, Camera, AXIS_NORMALS};
pub use column::ColumnRenderer;
pub use config::{CameraConfig, RendererKind};
pub use cpu::CpuRenderer;
pub use gpu::{find_adapter, is_software, GpuRenderer};
pub use image_out::{depth_to_rgb, save_depth_png, save_rgb_png, top_down_map};
pub use mesh_columns::MeshColumns;
pub use raycast::RayCaster;
pub use triangles::{box_triangles, world_triangles};

use crate::parallel::spread;

use crate::sim::{DronePose, TextureSet, World};

/// One camera image: RGB (3 bytes per pixel, row 0 at the top) and planar depth in metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    pub depth: Vec<f32>,
}

impl Frame {
    /// Sized for `width` x `height` pixels, its buffers kept (their contents are overwritten).
    pub fn reshape(&mut self, width: u32, height: u32) {
        let n = (width * height) as usize;
        self.width = width;
        self.height = height;
        self.rgb.resize(n * 3, 0);
        self.depth.resize(n, 0.0);
    }
}

/// Pixels a batch of views needs before it is spread over the cores: below it the fork-join
/// costs more than it saves, since waking a sleeping worker (and then the caller) can take
/// longer than a small view's whole env step. 8 or more 64-px views, or two 227-px ones,
/// spread.
pub const PARALLEL_PIXELS: usize = 1 << 15;

/// Whether `views` images of `pixels` each are worth spreading over the cores.
pub fn worth_parallel(views: usize, pixels: usize) -> bool {
    views > 1 && views * pixels >= PARALLEL_PIXELS
}

/// A world uploaded to a renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneId(pub usize);

pub trait Renderer: Send {
    /// Makes a world drawable; the returned id names it in `render`.
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId>;
    /// Draws one view per pose of the same scene, in one batch; `out` is resized to the batch.
    /// By default view by view through [`Renderer::views`], spread over the cores when
    /// [`worth_parallel`]; a renderer that draws whole batches (wgpu) has its own.
    fn render(&mut self, scene: SceneId, poses: &[DronePose], out: &mut Vec<Frame>) -> Result<()> {
        let pixels = self.camera().pixels();
        match self.views() {
            Some(views) => render_views(views, scene, poses, out, pixels),
            None => bail!("{} draws no single views and no batches", self.name()),
        }
    }
    fn camera(&self) -> Camera;
    fn name(&self) -> String;
    /// The renderer as one that draws a view at a time from any thread, if it is one (both CPU
    /// renderers; wgpu draws batches).
    fn views(&self) -> Option<&dyn ViewRenderer> {
        None
    }
}

/// A renderer that draws single views from any thread: a caller spreading drones over the
/// cores does each view's own work (its reward, a reset's new frame) in the same pass, while
/// its frame is in the cache, instead of a parallel pass for each kind of work.
pub trait ViewRenderer: Sync {
    /// Draws the view from `pose` into `frame`, resized to the camera.
    fn draw(&self, scene: SceneId, pose: &DronePose, frame: &mut Frame) -> Result<()>;
}

/// A batch drawn view by view: spread over the cores when [`worth_parallel`].
fn render_views(
    views: &dyn ViewRenderer,
    scene: SceneId,
    poses: &[DronePose],
    out: &mut Vec<Frame>,
    pixels: usize,
) -> Result<()> {
    out.resize_with(poses.len(), Frame::default);
    spread(out, worth_parallel(poses.len(), pixels), |i, frame| {
        views.draw(scene, &poses[i], frame)
    })
}

/// The renderer a config gets and why: `auto` draws with wgpu on a hardware adapter and with the
/// column renderer on a software one (or none), which is faster there for the same picture.
pub struct Choice {
    pub kind: RendererKind,
    pub why: String,
    adapter: Option<wgpu::Adapter>,
}

impl Choice {
    pub fn new(kind: RendererKind) -> Result<Choice> {
        let asked = |why: &str| Choice {
            kind,
            why: why.into(),
            adapter: None,
        };
        Ok(match kind {
            RendererKind::Cpu => asked("camera.renderer = \"cpu\""),
            RendererKind::Raycast => asked("camera.renderer = \"raycast\""),
            RendererKind::Gpu => Choice {
                adapter: Some(find_adapter()?),
                ..asked("camera.renderer = \"gpu\"")
            },
            RendererKind::Auto => match find_adapter() {
                Ok(a) => {
                    let info = a.get_info();
                    let name = format!("{} ({:?})", info.name, info.backend);
                    if is_software(&info) {
                        Choice {
                            kind: RendererKind::Cpu,
                            why: format!("auto: the wgpu adapter {name} is a software one"),
                            adapter: None,
                        }
                    } else {
                        Choice {
                            kind: RendererKind::Gpu,
                            why: format!("auto: hardware adapter {name}"),
                            adapter: Some(a),
                        }
                    }
                }
                Err(_) => Choice {
                    kind: RendererKind::Cpu,
                    why: "auto: no wgpu adapter".into(),
                    adapter: None,
                },
            },
        })
    }

    /// The renderer, its name saying why it was chosen (`navrl envs` and `render` print it).
    pub fn build(self, cam: Camera, textures: Arc<TextureSet>) -> Result<Box<dyn Renderer>> {
        let renderer: Box<dyn Renderer> = match self.kind {
            RendererKind::Gpu => match self.adapter {
                Some(a) => Box::new(GpuRenderer::on_adapter(a, cam, textures)?),
                None => Box::new(GpuRenderer::new(cam, textures)?),
            },
            RendererKind::Raycast => Box::new(RayCaster::new(cam, textures)),
            // `new` resolves auto; an unresolved one draws on the CPU.
            RendererKind::Cpu | RendererKind::Auto => Box::new(CpuRenderer::new(cam, textures)),
        };
        Ok(Box::new(Chosen {
            renderer,
            why: self.why,
        }))
    }
}

/// A renderer with the reason it was picked, in its name.
struct Chosen {
    renderer: Box<dyn Renderer>,
    why: String,
}

impl Renderer for Chosen {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        self.renderer.add_scene(world)
    }

    fn render(&mut self, scene: SceneId, poses: &[DronePose], out: &mut Vec<Frame>) -> Result<()> {
        self.renderer.render(scene, poses, out)
    }

    fn camera(&self) -> Camera {
        self.renderer.camera()
    }

    fn name(&self) -> String {
        format!("{} ({})", self.renderer.name(), self.why)
    }

    fn views(&self) -> Option<&dyn ViewRenderer> {
        self.renderer.views()
    }
}

/// The renderer a config asks for (see [`Choice`]).
pub fn make_renderer(cfg: &CameraConfig, textures: Arc<TextureSet>) -> Result<Box<dyn Renderer>> {
    Choice::new(cfg.renderer)?.build(Camera::from_config(cfg), textures)
}
