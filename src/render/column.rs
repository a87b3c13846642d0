//! The column renderer: the ray caster's picture at a cost per image column, for CPUs.
//!
//! The camera is level, so every pixel of a column shares the ray's horizontal part: each box
//! meets the column over one interval [a, b] of distance, found once per column, and only the
//! vertical slope changes from row to row. Boxes come from the plan grid's walk outwards from
//! the camera, which ends once a box spanning floor to ceiling is in front of every row; each
//! row keeps the nearest entry (the ray caster's own slab test with the same floats, so the
//! distances are the same bits). Shading reads textures pre-lit once per scene and face normal.

// The AVX2 column walk is called behind `simd::level`'s check of what the CPU has.
#![allow(unsafe_code)]

use std::sync::Arc;

use anyhow::{bail, Result};
use std::cell::RefCell;

use super::block_flush::{self, BLOCK};
use super::camera::{shade, Basis, Camera, AXIS_NORMALS};
use super::plan_grid::PlanGrid;
use super::{Frame, Renderer, SceneId, ViewRenderer};
use crate::sim::{texel_coord, Block, DronePose, TextureSet, World, TEXTURE_SIZE};

/// A row's hit packed as `box << 3 | normal index`; this one for none.
pub(super) const NO_HIT: u32 = u32::MAX;
const TEXELS: usize = TEXTURE_SIZE * TEXTURE_SIZE;

pub struct ColumnRenderer {
    camera: Camera,
    textures: Arc<TextureSet>,
    scenes: Vec<Scene>,
    /// Per image row: the ray's vertical component (its forward one is 1) and its inverse.
    slope: Vec<f32>,
    inv_slope: Vec<f32>,
    /// Per image row: the normal index of a top or bottom face its ray enters.
    up_code: Vec<u32>,
}

thread_local! {
    /// Each thread's scratch, grown to the largest view it drew, so a step allocates nothing.
    /// A thread's, not a view's: views are drawn from whichever thread takes them.
    static SCRATCH: RefCell<ColumnScratch> = RefCell::default();
}

struct Scene {
    world: Arc<World>,
    grid: PlanGrid,
    /// Texture layers lit for each of the six axis normals: `lit[slot[layer] * 6 + normal]`,
    /// RGB in a u32's low bytes (one load a pixel). Side faces are stored texel column after
    /// texel column, the order a wall's run down an image column reads them.
    slot: Vec<u32>,
    lit: Vec<Box<[u32; TEXELS]>>,
    /// 1 / tile size: exact for the built-in 1 m tiles (a power of two).
    inv_tile: f32,
}

/// A thread's scratch for drawing columns (the mesh column renderer's too).
#[derive(Default)]
pub(super) struct ColumnScratch {
    pub(super) best: Vec<f32>,
    /// Per row: the box and face hit (`box << 3 | normal`), or `NO_HIT`.
    pub(super) hit: Vec<u32>,
    /// The colours and depths of a block of columns, column after column.
    pub(super) colour: Vec<u32>,
    pub(super) depth: Vec<f32>,
    /// Per row of a run: the texel it reads.
    pub(super) texel: Vec<u32>,
    /// Per box: the column that last tested it, so a box listed in several cells is tested once.
    pub(super) seen: Vec<u32>,
    pub(super) column: u32,
    /// Past this distance every row of the column has met something nearer: the walk stops.
    pub(super) done: f32,
    /// The frames this thread drew last (their RGB buffers' addresses): one of them is still
    /// in its cache, any other is worth prefetching.
    pub(super) recent: [usize; 2],
}

impl ColumnScratch {
    /// Sized for views of `h` rows over `items` boxes or polygons; whether `frame` is cold (not
    /// one of the two this thread drew last, which are still in its cache): worth prefetching.
    pub(super) fn prepare(&mut self, h: usize, items: usize, frame: &Frame) -> bool {
        self.best.resize(h, 0.0);
        self.hit.resize(h, NO_HIT);
        self.seen.resize(items, 0);
        self.colour.resize(BLOCK * h, 0);
        self.depth.resize(BLOCK * h, 0.0);
        self.texel.resize(h, 0);
        let at = frame.rgb.as_ptr() as usize;
        let cold = !self.recent.contains(&at);
        self.recent = [at, self.recent[0]];
        cold
    }
}

/// One column's ray: origin, horizontal direction and its inverse, the camera's range.
struct ColumnRay {
    o: [f32; 3],
    d: [f32; 2],
    inv: [f32; 2],
    near: f32,
    far: f32,
}

impl ColumnRenderer {
    pub fn new(camera: Camera, textures: Arc<TextureSet>) -> Self {
        let slope = camera.row_slopes();
        let inv_slope = slope.iter().map(|s| 1.0 / s).collect();
        let up_code = slope
            .iter()
            .map(|s| 4 + u32::from(s.signum() > 0.0))
            .collect();
        ColumnRenderer {
            camera,
            textures,
            scenes: vec![],
            slope,
            inv_slope,
            up_code,
        }
    }
}

// The ray caster's comparisons (glam's), so ties and infinities resolve the same way.
#[inline(always)]
fn mn(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}
#[inline(always)]
fn mx(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// Moves `column` on to the next column's mark, with which `seen` marks the items a column has
/// tested (an item listed in several cells is tested once); on wrapping every mark is cleared.
#[inline(always)]
pub(super) fn next_column(column: &mut u32, seen: &mut [u32]) {
    *column = column.wrapping_add(1);
    if *column == 0 {
        seen.fill(0);
        *column = 1;
    }
}

/// The largest distance in a column, eight lanes at a time (a serial max chain is slow).
#[inline(always)]
pub(super) fn farthest(best: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let chunks = best.chunks_exact(8);
    let tail = chunks.remainder().iter().copied().fold(0.0, mx);
    for c in chunks {
        for (l, &x) in lanes.iter_mut().zip(c) {
            *l = mx(*l, x);
        }
    }
    lanes.into_iter().fold(tail, mx)
}

struct View<'a> {
    cam: &'a Camera,
    scene: &'a Scene,
    slope: &'a [f32],
    inv_slope: &'a [f32],
    up_code: &'a [u32],
}

impl View<'_> {
    /// Draws with AVX2 where the CPU has it (eight rows per instruction instead of four, and
    /// blocks written to the frame through 8x8 transposes); the same float operations either
    /// way, so the same pictures.
    fn draw(&self, pose: &DronePose, frame: &mut Frame, s: &mut ColumnScratch) {
        #[cfg(target_arch = "x86_64")]
        if navrl_kernels::simd::level() >= navrl_kernels::simd::Level::Avx2 {
            // SAFETY: `simd::level` is never above what the CPU has: here AVX2.
            unsafe { self.draw_avx2(pose, frame, s) };
            return;
        }
        self.draw_with(pose, frame, s, block_flush::flush);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn draw_avx2(&self, pose: &DronePose, frame: &mut Frame, s: &mut ColumnScratch) {
        self.draw_with(pose, frame, s, |f, px0, n, c, d| {
            block_flush::flush_avx2(f, px0, n, c, d)
        });
    }

    #[inline(always)]
    fn draw_with(
        &self,
        pose: &DronePose,
        frame: &mut Frame,
        s: &mut ColumnScratch,
        flush: impl Fn(&mut Frame, usize, usize, &[u32], &[f32]),
    ) {
        let cam = self.cam;
        let (w, h) = (cam.width as usize, cam.height as usize);
        frame.reshape(cam.width, cam.height);
        let blocks = &self.scene.world.blocks;
        let cold = s.prepare(h, blocks.len(), frame);
        let basis = Basis::at(pose);
        for px in 0..w {
            if cold && px % BLOCK == 0 {
                block_flush::prefetch(frame, px, BLOCK.min(w - px));
            }
            let nx = 2.0 * (px as f32 + 0.5) / w as f32 - 1.0;
            let dir = basis.forward + basis.right * (nx * cam.tan_h);
            let ray = ColumnRay {
                o: basis.origin.into(),
                d: [dir.x, dir.y],
                inv: [1.0 / dir.x, 1.0 / dir.y],
                near: cam.near,
                far: cam.far,
            };
            next_column(&mut s.column, &mut s.seen);
            s.best.fill(cam.far);
            s.hit.fill(NO_HIT);
            s.done = f32::INFINITY;
            for &i in self.scene.grid.always() {
                self.visit(&ray, i, s);
            }
            let walked =
                self.scene
                    .grid
                    .walk((ray.o[0], ray.o[1]), (ray.d[0], ray.d[1]), |t_in, ids| {
                        if t_in > s.done || t_in >= ray.far {
                            return false;
                        }
                        for &i in ids {
                            self.visit(&ray, i, s);
                        }
                        true
                    });
            if !walked {
                for i in 0..blocks.len() as u32 {
                    self.visit(&ray, i, s);
                }
            }
            self.shade_column(&ray, px % BLOCK, s);
            if px % BLOCK == BLOCK - 1 || px + 1 == w {
                flush(frame, px - px % BLOCK, px % BLOCK + 1, &s.colour, &s.depth);
            }
        }
    }

    /// Tests box `i` once per column. A box from floor to ceiling entered in front of the near
    /// plane hides whatever lies beyond the farthest row's hit so far.
    #[inline(always)]
    fn visit(&self, ray: &ColumnRay, i: u32, s: &mut ColumnScratch) {
        if s.seen[i as usize] == s.column {
            return;
        }
        s.seen[i as usize] = s.column;
        let b = &self.scene.world.blocks[i as usize];
        if self.test_box(ray, b, i, s) && b.min.z <= 0.0 && b.max.z >= self.scene.world.height_m {
            s.done = mn(s.done, farthest(&s.best));
        }
    }

    /// Tests box `b` against every row it can reach; true when the ray's horizontal part enters
    /// its side in front of the near plane.
    #[inline(always)]
    fn test_box(&self, ray: &ColumnRay, b: &Block, id: u32, s: &mut ColumnScratch) -> bool {
        let tx0 = (b.min.x - ray.o[0]) * ray.inv[0];
        let tx1 = (b.max.x - ray.o[0]) * ray.inv[0];
        let ty0 = (b.min.y - ray.o[1]) * ray.inv[1];
        let ty1 = (b.max.y - ray.o[1]) * ray.inv[1];
        let (lo_x, hi_x) = (mn(tx0, tx1), mx(tx0, tx1));
        let (lo_y, hi_y) = (mn(ty0, ty1), mx(ty0, ty1));
        // A ray in a face's plane makes one slab NaN (0 * inf); the ray caster's comparisons
        // then ignore it, as IEEE maxNum/minNum do.
        let a = lo_x.max(lo_y);
        let bb = hi_x.min(hi_y);
        // Past `done` every row already has something nearer.
        if a > bb || bb < ray.near || a > s.done {
            return false;
        }
        let (ta, tb) = (mx(a, ray.near), mn(bb, ray.far));
        if ta > tb {
            return false;
        }
        let zlo = b.min.z - ray.o[2];
        let zhi = b.max.z - ray.o[2];
        // The slopes whose rays pass through the box's height somewhere in [ta, tb], as rows
        // (one more on each side: the exact test below decides).
        let (s_lo, s_hi) = (mn(zlo / ta, zlo / tb), mx(zhi / ta, zhi / tb));
        let h = self.slope.len();
        let row = |sl: f32| (1.0 - sl / self.cam.tan_v) * (h as f32 * 0.5) - 0.5;
        let first = (row(s_hi).floor() as isize - 1).max(0) as usize;
        let last = (row(s_lo).ceil() as isize + 1).min(h as isize - 1);
        if last < first as isize {
            return a >= ray.near;
        }
        let last = last as usize;
        // With the near plane in front of the side (a >= near) a row enters the side at a or the
        // top or bottom beyond it; with the camera over or under the box only those.
        // (With the y slab NaN the ray caster's axis test falls through to z on every row.)
        let side_up = lo_y.is_nan();
        let side = if lo_x >= lo_y {
            u32::from(ray.d[0].signum() > 0.0)
        } else {
            2 + u32::from(ray.d[1].signum() > 0.0)
        };
        let n = last + 1 - first;
        let (best, hit) = (&mut s.best[first..][..n], &mut s.hit[first..][..n]);
        let (inv, up) = (&self.inv_slope[first..][..n], &self.up_code[first..][..n]);
        let (near, side_up) = (ray.near, u32::from(side_up));
        // Branch-free over equal-length slices, so the compiler runs it four rows at a time.
        for i in 0..n {
            let tz0 = zlo * inv[i];
            let tz1 = zhi * inv[i];
            let (lo_z, hi_z) = (mn(tz0, tz1), mx(tz0, tz1));
            let t = mx(a, lo_z);
            let ok = u32::from(t >= near) & u32::from(t <= mn(bb, hi_z)) & u32::from(t < best[i]);
            // The outward normal faces the ray: -sign(d) on the entered axis.
            let top = side_up | u32::from(lo_z > a);
            let code = id << 3 | (top * up[i] + (1 - top) * side);
            let mask = ok.wrapping_neg();
            best[i] = f32::from_bits(t.to_bits() & mask | best[i].to_bits() & !mask);
            hit[i] = code & mask | hit[i] & !mask;
        }
        a >= ray.near
    }

    /// Shades the column run by run: a side face keeps its distance and its texel column over
    /// a run, so only the height changes; a top or bottom face is looked up per row. Colours
    /// go down the column first, then into the frame's rows with the depths.
    #[inline(always)]
    fn shade_column(&self, ray: &ColumnRay, k: usize, s: &mut ColumnScratch) {
        let h = self.slope.len();
        let inv_tile = self.scene.inv_tile;
        let blocks = &self.scene.world.blocks;
        s.depth[k * h..(k + 1) * h].copy_from_slice(&s.best);
        let column = &mut s.colour[k * h..(k + 1) * h];
        let mut py = 0;
        while py < h {
            let code = s.hit[py];
            let end = py + run_length(&s.hit[py..], code);
            let colour = &mut column[py..end];
            if code == NO_HIT {
                colour.fill(0);
                py = end;
                continue;
            }
            let (id, n) = ((code >> 3) as usize, (code & 7) as usize);
            let slot = self.scene.slot[blocks[id].layer as usize] as usize;
            let lit = &self.scene.lit[slot * 6 + n];
            if n < 4 {
                let t = s.best[py];
                let u = if n < 2 {
                    ray.o[1] + ray.d[1] * t
                } else {
                    ray.o[0] + ray.d[0] * t
                };
                let texels = &lit[texel_coord(u * inv_tile) * TEXTURE_SIZE..][..TEXTURE_SIZE];
                let slope = &self.slope[py..end];
                let at = &mut s.texel[..slope.len()];
                // Addresses first (four rows at a time), then the lookups.
                for i in 0..slope.len() {
                    at[i] = texel_coord((ray.o[2] + slope[i] * t) * inv_tile) as u32;
                }
                for (c, &a) in colour.iter_mut().zip(at.iter()) {
                    *c = texels[a as usize];
                }
            } else {
                let ts = &s.best[py..end];
                let at = &mut s.texel[..ts.len()];
                for i in 0..ts.len() {
                    let x = texel_coord((ray.o[0] + ray.d[0] * ts[i]) * inv_tile);
                    let y = texel_coord((ray.o[1] + ray.d[1] * ts[i]) * inv_tile);
                    at[i] = (y * TEXTURE_SIZE + x) as u32;
                }
                for (c, &a) in colour.iter_mut().zip(at.iter()) {
                    *c = lit[a as usize];
                }
            }
            py = end;
        }
    }
}

/// How many rows from the first have its hit: eight compared at a time.
#[inline(always)]
pub(super) fn run_length(hits: &[u32], code: u32) -> usize {
    let mut n = 0;
    for c in hits.chunks_exact(8) {
        if c.iter().fold(true, |all, &x| all & (x == code)) {
            n += 8;
        } else {
            return n + c.iter().take_while(|&&x| x == code).count();
        }
    }
    n + hits[n..].iter().take_while(|&&x| x == code).count()
}

impl Renderer for ColumnRenderer {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        if !world.triangles.is_empty() {
            bail!(
                "{} has meshes: the column renderer draws boxes only (camera.renderer = \"cpu\" draws both)",
                world.name
            );
        }
        let tex = &self.textures;
        let mut slot = vec![u32::MAX; tex.layers.len()];
        let mut lit = vec![];
        for b in &world.blocks {
            let l = b.layer as usize;
            if l >= tex.layers.len() {
                bail!(
                    "world {} uses texture layer {l} of {}",
                    world.name,
                    tex.layers.len()
                );
            }
            if slot[l] != u32::MAX {
                continue;
            }
            slot[l] = (lit.len() / 6) as u32;
            for (k, n) in AXIS_NORMALS.into_iter().enumerate() {
                let mut t = Box::new([0u32; TEXELS]);
                for (i, &src) in tex.layers[l].iter().enumerate() {
                    let [r, g, b] = shade(src, [1.0; 3], n, &world.light);
                    let (x, y) = (i % TEXTURE_SIZE, i / TEXTURE_SIZE);
                    let at = if k < 4 { x * TEXTURE_SIZE + y } else { i };
                    t[at] = u32::from_le_bytes([r, g, b, 0]);
                }
                lit.push(t);
            }
        }
        self.scenes.push(Scene {
            grid: PlanGrid::new(&world.blocks, world.size),
            inv_tile: 1.0 / tex.tile_m,
            world,
            slot,
            lit,
        });
        Ok(SceneId(self.scenes.len() - 1))
    }

    fn camera(&self) -> Camera {
        self.camera
    }

    fn name(&self) -> String {
        "cpu column renderer".into()
    }

    fn views(&self) -> Option<&dyn ViewRenderer> {
        Some(self)
    }
}

impl ViewRenderer for ColumnRenderer {
    fn draw(&self, scene: SceneId, pose: &DronePose, frame: &mut Frame) -> Result<()> {
        let Some(scene) = self.scenes.get(scene.0) else {
            bail!("unknown scene {}", scene.0)
        };
        let view = View {
            cam: &self.camera,
            scene,
            slope: &self.slope,
            inv_slope: &self.inv_slope,
            up_code: &self.up_code,
        };
        SCRATCH.with_borrow_mut(|s| view.draw(pose, frame, s));
        Ok(())
    }
}
