//! The CPU renderer of worlds with meshes: one ray per pixel centre through a BVH over every
//! triangle, the boxes' faces among them (two triangles each). The same camera, texturing and
//! shading as the box renderers; a mesh triangle is seen from both sides, lit on the side the
//! camera is on (the GPU draws each one twice, once per winding, for the same picture).

use std::sync::Arc;

use anyhow::{bail, Result};

use super::bvh::Bvh;
use super::camera::{Camera, AXIS_NORMALS};
use super::raycast::draw_rays;
use super::{render_views, Frame, Renderer, SceneId, ViewRenderer};
use crate::sim::{Block, DronePose, TextureSet, Vec3, World};

pub struct MeshCaster {
    camera: Camera,
    textures: Arc<TextureSet>,
    scenes: Vec<Scene>,
}

struct Scene {
    world: Arc<World>,
    bvh: Bvh,
    /// Per triangle: its unit normal and texture layer.
    faces: Vec<(Vec3, u32)>,
}

impl MeshCaster {
    pub fn new(camera: Camera, textures: Arc<TextureSet>) -> Self {
        MeshCaster {
            camera,
            textures,
            scenes: vec![],
        }
    }

    fn draw_view(&self, scene: &Scene, pose: &DronePose, frame: &mut Frame) {
        let cam = &self.camera;
        let light = &scene.world.light;
        draw_rays(cam, &self.textures, light, pose, frame, |o, dir| {
            let (t, k) = scene.bvh.nearest(o, dir, cam.near, cam.far)?;
            let (n, layer) = scene.faces[k as usize];
            Some((t, if n.dot(dir) > 0.0 { -n } else { n }, layer))
        });
    }
}

/// Every triangle of a world, the boxes' first: (vertices, normal, layer).
pub fn world_triangles(world: &World) -> Vec<([Vec3; 3], Vec3, u32)> {
    let mut out = Vec::with_capacity(world.blocks.len() * 12 + world.triangles.len());
    for b in &world.blocks {
        box_triangles(b, &mut out);
    }
    out.extend(world.triangles.iter().map(|t| (t.v, t.normal, t.layer)));
    out
}

/// A box's six faces as two triangles each, wound counter-clockwise seen from outside.
pub fn box_triangles(b: &Block, out: &mut Vec<([Vec3; 3], Vec3, u32)>) {
    for (k, &n) in AXIS_NORMALS.iter().enumerate() {
        let axis = k / 2;
        let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
        let corner = |s1: bool, s2: bool| {
            let mut p = if n[axis] > 0.0 { b.max } else { b.min };
            p[a1] = if s1 { b.max[a1] } else { b.min[a1] };
            p[a2] = if s2 { b.max[a2] } else { b.min[a2] };
            p
        };
        let q = [
            corner(false, false),
            corner(true, false),
            corner(true, true),
            corner(false, true),
        ];
        // (a1, a2) runs counter-clockwise around +axis.
        let (t1, t2) = if n[axis] > 0.0 {
            ([q[0], q[1], q[2]], [q[0], q[2], q[3]])
        } else {
            ([q[0], q[2], q[1]], [q[0], q[3], q[2]])
        };
        out.push((t1, n, b.layer));
        out.push((t2, n, b.layer));
    }
}

impl Renderer for MeshCaster {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        let all = world_triangles(&world);
        let verts: Vec<[Vec3; 3]> = all.iter().map(|t| t.0).collect();
        self.scenes.push(Scene {
            bvh: Bvh::build(&verts),
            faces: all.iter().map(|t| (t.1, t.2)).collect(),
            world,
        });
        Ok(SceneId(self.scenes.len() - 1))
    }

    fn render(&mut self, scene: SceneId, poses: &[DronePose], out: &mut Vec<Frame>) -> Result<()> {
        let pixels = self.camera.pixels();
        render_views(self, scene, poses, out, pixels)
    }

    fn views(&self) -> Option<&dyn ViewRenderer> {
        Some(self)
    }

    fn camera(&self) -> Camera {
        self.camera
    }

    fn name(&self) -> String {
        "mesh ray caster (BVH)".into()
    }
}

impl ViewRenderer for MeshCaster {
    fn draw(&self, scene: SceneId, pose: &DronePose, frame: &mut Frame) -> Result<()> {
        let Some(s) = self.scenes.get(scene.0) else {
            bail!("unknown scene {}", scene.0)
        };
        self.draw_view(s, pose, frame);
        Ok(())
    }
}
