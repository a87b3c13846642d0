//! The ray caster over the world's boxes and triangles: the oracle the other renderers' images
//! are tested against. One ray per pixel centre, the nearest of the slab test over every box
//! and the triangle test over every triangle (seen from both sides, lit on the camera's).

use std::sync::Arc;

use anyhow::{bail, Result};

use super::camera::{face_uv, shade, Basis, Camera};
use super::triangles::{albedo, shading_normal, Prepared};
use super::{Frame, Renderer, SceneId, ViewRenderer};
use crate::sim::{Block, DronePose, TextureSet, Tri, Vec3, World};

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
        frame.reshape(cam.width, cam.height);
        let o = basis.origin;
        for py in 0..h {
            let ny = 1.0 - 2.0 * (py as f32 + 0.5) / h as f32;
            for px in 0..w {
                let nx = 2.0 * (px as f32 + 0.5) / w as f32 - 1.0;
                // Planar depth: the ray's forward component is 1, so t is the depth itself.
                let dir =
                    basis.forward + basis.right * (nx * cam.tan_h) + basis.up * (ny * cam.tan_v);
                let i = py * w + px;
                let boxes = nearest_hit(&world.blocks, o, dir, cam.near, cam.far);
                let far = boxes.map_or(cam.far, |b| b.0);
                let hit = match nearest_triangle(&world.triangles, o, dir, cam.near, far) {
                    Some((t, side, tri)) => {
                        let p = o + dir * t;
                        let albedo = albedo(&self.textures, &world.images, tri, p);
                        let normal = shading_normal(tri, p, side);
                        Some((t, shade(albedo, tri.tint, normal, &world.light)))
                    }
                    None => boxes.map(|(t, normal, layer)| {
                        let (u, v) = face_uv(o + dir * t, normal);
                        let albedo = self.textures.texel(layer, u, v);
                        (t, shade(albedo, [1.0; 3], normal, &world.light))
                    }),
                };
                match hit {
                    Some((t, c)) => {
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

/// The closest triangle a ray meets within [near, far): (t, normal on the ray's side, it).
fn nearest_triangle(
    tris: &[Tri],
    o: Vec3,
    d: Vec3,
    near: f32,
    far: f32,
) -> Option<(f32, Vec3, &Tri)> {
    let mut best = None;
    let mut best_t = far;
    for tri in tris {
        if let Some(t) = Prepared::new(&tri.v).hit(o, d, near, best_t) {
            best_t = t;
            let n = if tri.normal.dot(d) > 0.0 {
                -tri.normal
            } else {
                tri.normal
            };
            best = Some((t, n, tri));
        }
    }
    best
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
