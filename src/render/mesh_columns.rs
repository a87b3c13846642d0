//! The CPU renderer of worlds with meshes, a column at a time: the camera is level, so the rays
//! of an image column lie in one vertical plane. Each triangle near the column's horizontal ray
//! (the plan grid's walk, nearest cells first) meets that plane in a segment, and the segment
//! gives the depth of every row whose ray crosses it with one division. The walk ends once
//! every row has met something nearer than the next cell. The boxes' faces are triangles here
//! too; shading is the ray caster's, a triangle lit on the side the camera is on.

use std::cell::RefCell;
use std::sync::Arc;

use anyhow::{bail, Result};

use super::camera::{brightness, Basis, Camera};
use super::column::farthest;
use super::plan_grid::PlanGrid;
use super::triangles::{albedo, shading_normal, world_triangles};
use super::{Frame, Renderer, SceneId, ViewRenderer};
use crate::sim::mesh::Texels;
use crate::sim::{DronePose, Light, TextureSet, Tri, Vec3, World};

pub struct MeshColumns {
    camera: Camera,
    textures: Arc<TextureSet>,
    scenes: Vec<Scene>,
    /// Per image row: the ray's vertical component (its forward one is 1).
    slope: Vec<f32>,
}

struct Scene {
    grid: PlanGrid,
    tris: Vec<[Vec3; 3]>,
    /// Every triangle whole, for its normal and texture where a pixel shows it.
    faces: Vec<Tri>,
    images: Vec<Texels>,
    light: Light,
    /// Per triangle and side (its normal's, then the other): the material's and the light's
    /// colours times the Lambert and ambient terms, over 255, which a texel's channels are
    /// multiplied by.
    lit: Vec<[[f32; 3]; 2]>,
}

#[derive(Default)]
struct Scratch {
    best: Vec<f32>,
    hit: Vec<u32>,
    /// Per triangle: the column that last took it, so one listed in several cells counts once.
    seen: Vec<u32>,
    column: u32,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::default();
}

const NO_HIT: u32 = u32::MAX;

/// Plan cells hold about this many triangles (but are never smaller than `MIN_CELL_M`).
const TRIS_PER_CELL: f32 = 4.0;
const MIN_CELL_M: f32 = 0.25;

impl MeshColumns {
    pub fn new(camera: Camera, textures: Arc<TextureSet>) -> Self {
        MeshColumns {
            slope: camera.row_slopes(),
            camera,
            textures,
            scenes: vec![],
        }
    }

    fn draw_view(&self, scene: &Scene, pose: &DronePose, frame: &mut Frame, s: &mut Scratch) {
        let cam = &self.camera;
        let basis = Basis::at(pose);
        let (w, h) = (cam.width as usize, cam.height as usize);
        frame.reshape(cam.width, cam.height);
        s.best.resize(h, 0.0);
        s.hit.resize(h, NO_HIT);
        s.seen.resize(scene.tris.len(), u32::MAX);
        let o = basis.origin;
        for px in 0..w {
            let nx = 2.0 * (px as f32 + 0.5) / w as f32 - 1.0;
            let along = basis.forward + basis.right * (nx * cam.tan_h);
            s.best.fill(cam.far);
            s.hit.fill(NO_HIT);
            s.column = s.column.wrapping_add(1);
            if s.column == u32::MAX {
                s.seen.fill(u32::MAX);
                s.column = 0;
            }
            let column = Column {
                o,
                // The plane's normal: horizontal, across the column's direction.
                across: Vec3::new(along.y, -along.x, 0.0),
                forward: basis.forward,
                near: cam.near,
                slope: &self.slope,
                tan_v: cam.tan_v,
            };
            for &i in scene.grid.always() {
                column.take(scene, i, s);
            }
            let mut done = farthest(&s.best);
            let inside = scene.grid.walk((o.x, o.y), (along.x, along.y), |t, ids| {
                if t > done {
                    return false;
                }
                for &i in ids {
                    column.take(scene, i, s);
                }
                done = farthest(&s.best);
                true
            });
            if !inside {
                for i in 0..scene.tris.len() as u32 {
                    column.take(scene, i, s);
                }
            }
            for py in 0..h {
                let i = py * w + px;
                let k = s.hit[py];
                if k == NO_HIT {
                    frame.rgb[i * 3..i * 3 + 3].fill(0);
                    frame.depth[i] = cam.far;
                    continue;
                }
                let t = s.best[py];
                let dir = along + basis.up * self.slope[py];
                let face = &scene.faces[k as usize];
                let back = face.normal.dot(dir) > 0.0;
                let p = o + dir * t;
                let albedo = albedo(&self.textures, &scene.images, face, p);
                let smooth: [f32; 3];
                let lit = match face.smooth {
                    None => &scene.lit[k as usize][usize::from(back)],
                    Some(_) => {
                        let side = if back { -face.normal } else { face.normal };
                        smooth = lit_by(face, shading_normal(face, p, side), &scene.light);
                        &smooth
                    }
                };
                for c in 0..3 {
                    // shade()'s colour, rounded by adding a half (round() is a libm call).
                    let x = (albedo[c] as f32 * lit[c]).clamp(0.0, 1.0) * 255.0;
                    frame.rgb[i * 3 + c] = (x + 0.5) as u8;
                }
                frame.depth[i] = t;
            }
        }
    }
}

/// What a texel's channels of `t` are multiplied by where it is lit by `normal`: its material's
/// and the light's colours times the Lambert and ambient terms, over 255.
fn lit_by(t: &Tri, normal: Vec3, light: &Light) -> [f32; 3] {
    let b = brightness(normal, light);
    std::array::from_fn(|c| t.tint[c] * light.tint[c] * b / 255.0)
}

/// One image column's plane.
struct Column<'a> {
    o: Vec3,
    /// Across the column's horizontal direction (whose forward component is 1).
    across: Vec3,
    forward: Vec3,
    near: f32,
    slope: &'a [f32],
    tan_v: f32,
}

impl Column<'_> {
    /// Triangle `i` in the column: the rows its segment in the plane crosses keep its depth
    /// where it is the nearest yet.
    #[inline]
    fn take(&self, scene: &Scene, i: u32, s: &mut Scratch) {
        if s.seen[i as usize] == s.column {
            return;
        }
        s.seen[i as usize] = s.column;
        let t = &scene.tris[i as usize];
        let d = t.map(|v| (v - self.o).dot(self.across));
        let side = d.map(|x| x >= 0.0);
        if side[0] == side[1] && side[1] == side[2] {
            return;
        }
        // The two edges that cross the plane, each a point (depth, height above the camera).
        let mut ends = [(0.0f32, 0.0f32); 2];
        let mut n = 0;
        for (a, b) in [(0, 1), (1, 2), (2, 0)] {
            if side[a] != side[b] && n < 2 {
                let f = d[a] / (d[a] - d[b]);
                let p = t[a] + (t[b] - t[a]) * f;
                ends[n] = ((p - self.o).dot(self.forward), p.z - self.o.z);
                n += 1;
            }
        }
        let [(mut sa, mut za), (mut sb, mut zb)] = ends;
        // Only what lies in front of the near plane.
        if sa < self.near && sb < self.near {
            return;
        }
        if sa < self.near || sb < self.near {
            let f = (self.near - sa) / (sb - sa);
            let (sn, zn) = (self.near, za + (zb - za) * f);
            if sa < self.near {
                (sa, za) = (sn, zn);
            } else {
                (sb, zb) = (sn, zn);
            }
        }
        let (ma, mb) = (za / sa, zb / sb);
        let (lo, hi) = if ma < mb { (ma, mb) } else { (mb, ma) };
        // Rows run from the top (largest slope) down; row py has slope (1 - 2 (py + .5) / h) tan_v.
        let h = self.slope.len();
        let row_of = |m: f32| (1.0 - m / self.tan_v) * h as f32 * 0.5 - 0.5;
        let first = row_of(hi).ceil().max(0.0) as usize;
        let last = row_of(lo).floor().min(h as f32 - 1.0);
        if last < 0.0 {
            return;
        }
        let (ds, dz) = (sb - sa, zb - za);
        for py in first..=last as usize {
            let m = self.slope[py];
            if m < lo || m > hi {
                continue;
            }
            // Where z = m s along the segment.
            let den = dz - m * ds;
            let u = if den != 0.0 {
                ((m * sa - za) / den).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let depth = sa + u * ds;
            if depth >= self.near && depth < s.best[py] {
                s.best[py] = depth;
                s.hit[py] = i;
            }
        }
    }
}

impl Renderer for MeshColumns {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        let all = world_triangles(&world);
        let light = &world.light;
        let lit = all
            .iter()
            .map(|t| [t.normal, -t.normal].map(|n| lit_by(t, n, light)))
            .collect();
        let tris: Vec<[Vec3; 3]> = all.iter().map(|t| t.v).collect();
        let (w, h) = world.size;
        let cell_m = ((w * h * TRIS_PER_CELL / tris.len().max(1) as f32).sqrt()).max(MIN_CELL_M);
        let footprints = tris.iter().map(|t| {
            let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
            ((lo.x, lo.y), (hi.x, hi.y), false)
        });
        self.scenes.push(Scene {
            grid: PlanGrid::over(footprints, world.origin, world.size, cell_m),
            lit,
            tris,
            faces: all,
            images: world.images.clone(),
            light: light.clone(),
        });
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
        SCRATCH.with(|s| self.draw_view(sc, pose, frame, &mut s.borrow_mut()));
        Ok(())
    }
}
