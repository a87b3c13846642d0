//! The ray caster over the world's boxes: the oracle the GPU and column renderers' images are
//! tested against. One ray per pixel centre, nearest box by the slab test over every box.

use std::sync::Arc;

use anyhow::{bail, Result};

use super::camera::{face_uv, shade, Basis, Camera};
use super::{render_views, Frame, Renderer, SceneId, ViewRenderer};
use crate::sim::{Block, DronePose, TextureSet, Vec3, World};

pub struct RayCaster {
    camera: Camera,
    textures: Arc<TextureSet>,
    scenes: Vec<Arc<World>>,
}

impl RayCaster {
    pub fn new(camera: Camera, textures: Arc<TextureSet>) -> Self {
        RayCaster {
            camera,
            textures,
            scenes: vec![],
        }
    }

    fn draw_view(&self, world: &World, pose: &DronePose, frame: &mut Frame) {
        let cam = &self.camera;
        let basis = Basis::at(pose);
        let (w, h) = (cam.width as usize, cam.height as usize);
        frame.width = cam.width;
        frame.height = cam.height;
        frame.rgb.resize(w * h * 3, 0);
        frame.depth.resize(w * h, 0.0);
        for py in 0..h {
            let ny = 1.0 - 2.0 * (py as f32 + 0.5) / h as f32;
            for px in 0..w {
                let nx = 2.0 * (px as f32 + 0.5) / w as f32 - 1.0;
                // Planar depth: the ray's forward component is 1, so t is the depth itself.
                let dir =
                    basis.forward + basis.right * (nx * cam.tan_h) + basis.up * (ny * cam.tan_v);
                let i = py * w + px;
                match nearest_hit(&world.blocks, basis.origin, dir, cam.near, cam.far) {
                    Some((t, normal, layer)) => {
                        let p = basis.origin + dir * t;
                        let (u, v) = face_uv(p, normal);
                        let c = shade(self.textures.texel(layer, u, v), normal, &world.light);
                        frame.rgb[i * 3..i * 3 + 3].copy_from_slice(&c);
                        frame.depth[i] = t;
                    }
                    None => {
                        frame.rgb[i * 3..i * 3 + 3].fill(0);
                        frame.depth[i] = cam.far;
                    }
                }
            }
        }
    }
}

/// The closest box a ray enters within [near, far]: (t, outward normal, texture layer).
fn nearest_hit(
    blocks: &[Block],
    o: Vec3,
    d: Vec3,
    near: f32,
    far: f32,
) -> Option<(f32, Vec3, u32)> {
    let inv = Vec3::ONE / d;
    let mut best: Option<(f32, Vec3, u32)> = None;
    let mut best_t = far;
    for b in blocks {
        let t0 = (b.min - o) * inv;
        let t1 = (b.max - o) * inv;
        let lo = t0.min(t1);
        let hi = t0.max(t1);
        let t_enter = lo.max_element();
        let t_exit = hi.min_element();
        if t_enter > t_exit || t_exit < near || t_enter >= best_t || t_enter < near {
            continue;
        }
        let axis = if lo.x >= lo.y && lo.x >= lo.z {
            0
        } else if lo.y >= lo.z {
            1
        } else {
            2
        };
        let mut n = Vec3::ZERO;
        n[axis] = -d[axis].signum();
        best_t = t_enter;
        best = Some((t_enter, n, b.layer));
    }
    best
}

impl Renderer for RayCaster {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        self.scenes.push(world);
        Ok(SceneId(self.scenes.len() - 1))
    }

    fn render(&mut self, scene: SceneId, poses: &[DronePose], out: &mut Vec<Frame>) -> Result<()> {
        let pixels = (self.camera.width * self.camera.height) as usize;
        render_views(self, scene, poses, out, pixels)
    }

    fn views(&self) -> Option<&dyn ViewRenderer> {
        Some(self)
    }

    fn camera(&self) -> Camera {
        self.camera
    }

    fn name(&self) -> String {
        "ray caster (oracle)".into()
    }
}

impl ViewRenderer for RayCaster {
    fn draw(&self, scene: SceneId, pose: &DronePose, frame: &mut Frame) -> Result<()> {
        let Some(world) = self.scenes.get(scene.0) else {
            bail!("unknown scene {}", scene.0)
        };
        self.draw_view(world, pose, frame);
        Ok(())
    }
}
