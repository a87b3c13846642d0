//! The CPU renderer of worlds with meshes, a column at a time: the camera is level, so the rays
//! of an image column lie in one vertical plane. The triangles near the column's horizontal ray
//! (the plan grid's walk, nearest cells first, each triangle listed in the cells its footprint
//! touches) are cut by that plane (`cut`), and the walk ends once every row has met something
//! nearer than the next cell. Walls and floors, the bulk of a building, cost no division per
//! row; shading goes run by run (`shade`) and blocks of columns are written to the frame's rows
//! as the column renderer writes them. The boxes' faces are triangles here too; a triangle is
//! lit on the side the camera is on.

// The AVX2 draw is called behind `simd::level`'s check of what the CPU has.
#![allow(unsafe_code)]

mod closed;
mod cut;
mod faces;
mod polygons;
mod scene;
mod shade;

use std::cell::RefCell;
use std::sync::Arc;

use anyhow::{bail, Result};

use super::block_flush::{self, BLOCK};
use super::camera::{Basis, Camera};
use super::column::{farthest, next_column, ColumnScratch, NO_HIT};
use super::{Frame, Renderer, SceneId, ViewRenderer};
use crate::sim::{DronePose, TextureSet, Vec3, World};
use cut::Column;
use scene::Scene;
use shade::{shade_column, Ray};

pub struct MeshColumns {
    camera: Camera,
    textures: Arc<TextureSet>,
    scenes: Vec<Scene>,
    /// Per image row: the ray's vertical component (its forward one is 1) and its inverse.
    slope: Vec<f32>,
    inv_slope: Vec<f32>,
}

thread_local! {
    /// Each thread's scratch, grown to the largest view and scene it drew: a warm view
    /// allocates nothing.
    static SCRATCH: RefCell<ColumnScratch> = RefCell::default();
}

impl MeshColumns {
    pub fn new(camera: Camera, textures: Arc<TextureSet>) -> Self {
        let slope = camera.row_slopes();
        MeshColumns {
            inv_slope: slope.iter().map(|s| 1.0 / s).collect(),
            slope,
            camera,
            textures,
            scenes: vec![],
        }
    }

    /// Draws with AVX2 where the CPU has it: the same float operations either way (no fused
    /// multiply-adds), so the same pictures.
    fn draw_view(&self, scene: &Scene, pose: &DronePose, frame: &mut Frame, s: &mut ColumnScratch) {
        #[cfg(target_arch = "x86_64")]
        if navrl_kernels::simd::level() >= navrl_kernels::simd::Level::Avx2 {
            // SAFETY: `simd::level` is never above what the CPU has: here AVX2.
            unsafe { self.draw_avx2(scene, pose, frame, s) };
            return;
        }
        self.draw_with(scene, pose, frame, s, block_flush::flush);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn draw_avx2(&self, scene: &Scene, pose: &DronePose, frame: &mut Frame, s: &mut ColumnScratch) {
        self.draw_with(scene, pose, frame, s, |f, px0, n, c, d| {
            block_flush::flush_avx2(f, px0, n, c, d)
        });
    }

    #[inline(always)]
    fn draw_with(
        &self,
        scene: &Scene,
        pose: &DronePose,
        frame: &mut Frame,
        s: &mut ColumnScratch,
        flush: impl Fn(&mut Frame, usize, usize, &[u32], &[f32]),
    ) {
        let cam = &self.camera;
        let basis = Basis::at(pose);
        let (w, h) = (cam.width as usize, cam.height as usize);
        frame.reshape(cam.width, cam.height);
        let cold = s.prepare(h, scene.cuts.len(), frame);
        let o = basis.origin;
        for px in 0..w {
            if cold && px % BLOCK == 0 {
                block_flush::prefetch(frame, px, BLOCK.min(w - px));
            }
            let nx = 2.0 * (px as f32 + 0.5) / w as f32 - 1.0;
            let along = basis.forward + basis.right * (nx * cam.tan_h);
            next_column(&mut s.column, &mut s.seen);
            s.best.fill(cam.far);
            s.hit.fill(NO_HIT);
            // The plane's normal: horizontal, across the column's direction.
            let across = Vec3::new(along.y, -along.x, 0.0);
            let column = Column {
                o,
                across,
                forward: basis.forward,
                near: cam.near,
                tan_v: cam.tan_v,
                slope: &self.slope,
                inv_slope: &self.inv_slope,
            };
            take(&column, scene, scene.grid.always(), cam.far, s);
            let mut done = farthest(&s.best);
            let inside = scene.grid.walk((o.x, o.y), (along.x, along.y), |t, ids| {
                if t > done {
                    return false;
                }
                if !ids.is_empty() {
                    take(&column, scene, ids, done, s);
                    done = farthest(&s.best);
                }
                true
            });
            if !inside {
                for i in 0..scene.cuts.len() as u32 {
                    take(&column, scene, &[i], done, s);
                }
            }
            let k = px % BLOCK;
            s.depth[k * h..(k + 1) * h].copy_from_slice(&s.best);
            let ray = Ray {
                o,
                along,
                slope: &self.slope,
            };
            shade_column(
                scene,
                &ray,
                &s.best,
                &s.hit,
                &mut s.colour[k * h..(k + 1) * h],
                &mut s.texel,
            );
            if k == BLOCK - 1 || px + 1 == w {
                flush(frame, px - k, k + 1, &s.colour, &s.depth);
            }
        }
    }
}

/// Cuts the triangles `ids` that this column has not cut yet.
#[inline(always)]
fn take(column: &Column, scene: &Scene, ids: &[u32], done: f32, s: &mut ColumnScratch) {
    for &i in ids {
        if s.seen[i as usize] != s.column {
            s.seen[i as usize] = s.column;
            column.take(&scene.cuts[i as usize], i, done, &mut s.best, &mut s.hit);
        }
    }
}

impl Renderer for MeshColumns {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        self.scenes.push(Scene::new(&world, self.textures.clone()));
        Ok(SceneId(self.scenes.len() - 1))
    }

    fn views(&self) -> Option<&dyn ViewRenderer> {
        Some(self)
    }

    fn camera(&self) -> Camera {
        self.camera
    }

    fn name(&self) -> String {
        "cpu mesh column renderer".into()
    }
}

impl ViewRenderer for MeshColumns {
    fn draw(&self, scene: SceneId, pose: &DronePose, frame: &mut Frame) -> Result<()> {
        let Some(sc) = self.scenes.get(scene.0) else {
            bail!("unknown scene {}", scene.0)
        };
        SCRATCH.with_borrow_mut(|s| self.draw_view(sc, pose, frame, s));
        Ok(())
    }
}
