//! A world's triangles made ready for the mesh column renderer, once per scene: joined into
//! polygons (`polygons`), each sorted by how a column's vertical plane cuts it, marked where it
//! lies on a closed surface (`closed`), binned over the plan by the cells its footprint really
//! touches (not its bounding box's), and given what shading reads (`faces`); the textures lit
//! once for the lights they are seen under.

use std::borrow::Cow;
use std::sync::Arc;

use super::closed::on_closed_surfaces;
use super::faces::{face, lit_texel, Face, Smooth, FLAT, UNLIT};
use super::polygons::{join, Polygon};
use crate::render::plan_grid::PlanGrid;
use crate::render::triangles::world_triangles;
use crate::sim::mesh::Texels;
use crate::sim::{Light, TextureSet, Tri, Vec3, World, IMAGE_SIZE, TEXTURE_SIZE};

/// How a column's plane (vertical, through the camera) cuts a triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// In a vertical plane: a segment at one depth, which every row it spans sees there (walls,
    /// the sides of slabs and furniture, pillars' facets).
    Vertical,
    /// At one height: a row sees it at that height over its slope (floors, ceilings, tops).
    Horizontal,
    /// Any other: a slanted segment, met row by row.
    Slanted,
}

/// A triangle's normal may lean this far from the horizontal (its z component) and still be cut
/// as a vertical one: the depth then differs by at most this share of its height across it.
const VERTICAL_NZ: f32 = 1e-6;

impl Kind {
    fn of(v: &[Vec3], normal: Vec3) -> Kind {
        if v.iter().all(|p| p.z == v[0].z) {
            Kind::Horizontal
        } else if normal.z.abs() <= VERTICAL_NZ {
            Kind::Vertical
        } else {
            Kind::Slanted
        }
    }
}

/// What the column walk reads of a polygon (a triangle or a quad of two): its corners in
/// winding order, how many, and its kind.
#[derive(Debug, Clone, Copy)]
pub struct Cut {
    pub v: [Vec3; 4],
    pub n: u32,
    pub kind: Kind,
    /// Its normal where it lies on a closed surface (`closed`), else zero: seen from behind,
    /// such a polygon never shows.
    pub front: Vec3,
}

/// What the lit textures of one scene may take: the column renderer's share for a world of
/// boxes in twenty pool layers, more than twice over.
const TABLE_BYTES: usize = 6 << 20;

pub struct Scene {
    pub grid: PlanGrid,
    pub cuts: Vec<Cut>,
    pub faces: Vec<Face>,
    pub smooth: Vec<Smooth>,
    /// Textures lit once for a side's light, RGB in a u32's low bytes: one load a pixel.
    pub tables: Vec<Vec<u32>>,
    pool: Arc<TextureSet>,
    /// The world's images, each at the coarsest size that draws the same texels, and that side.
    images: Vec<(Texels, usize)>,
    pub light: Light,
    /// Towards the sun, unit length.
    pub sun: Vec3,
}

/// Plan cells hold about this many triangles (but are never smaller than `MIN_CELL_M`).
const TRIS_PER_CELL: f32 = 2.0;
const MIN_CELL_M: f32 = 0.25;

/// Scenes of this many triangles are prepared on two of rayon's threads; smaller ones, in a
/// few milliseconds, on the caller's.
const PARALLEL_TRIANGLES: usize = 1 << 16;

impl Scene {
    pub fn new(world: &World, pool: Arc<TextureSet>) -> Scene {
        // `world_triangles` without the copy where there are no boxes (100 MB for a million
        // triangles, a tenth of a second of page faults).
        let all: Cow<'_, [Tri]> = if world.blocks.is_empty() {
            Cow::Borrowed(&world.triangles)
        } else {
            Cow::Owned(world_triangles(world))
        };
        let light = world.light.clone();
        // Which triangles are closed is the longest part of a large world's load, and needs
        // nothing else: it runs beside the rest, on another core where there is one.
        let closed = || on_closed_surfaces(&all);
        let rest = || {
            let (polygons, faces, smooth) = polygons_and_faces(&all, &light, &pool);
            let cuts: Vec<Cut> = polygons
                .iter()
                .map(|p| Cut {
                    v: p.v,
                    n: p.n as u32,
                    kind: Kind::of(&p.v[..p.n], all[p.first].normal),
                    front: Vec3::ZERO,
                })
                .collect();
            let grid = bin(world, &cuts);
            (polygons, faces, smooth, grid, cuts)
        };
        let (closed, (polygons, mut faces, smooth, grid, mut cuts)) =
            if all.len() >= PARALLEL_TRIANGLES {
                rayon::join(closed, rest)
            } else {
                (closed(), rest())
            };
        for (c, p) in cuts.iter_mut().zip(&polygons) {
            if closed[p.first] {
                c.front = all[p.first].normal;
            }
        }
        let images: Vec<(Texels, usize)> = world.images.iter().map(coarsest).collect();
        let mut scene = Scene {
            grid,
            cuts,
            faces: vec![],
            smooth,
            tables: vec![],
            pool,
            images,
            sun: Vec3::from(light.sun).normalize_or_zero(),
            light,
        };
        scene.light_tables(&mut faces);
        scene.faces = faces;
        scene
    }

    /// Lit textures for the flat faces' sides, the most used (texture, light) pairs first, as
    /// many as [`TABLE_BYTES`] holds.
    fn light_tables(&mut self, faces: &mut [Face]) {
        use std::collections::HashMap;
        type Key = (u32, [u32; 3]);
        let key = |f: &Face, side: usize| (f.texture, f.lit[side].map(f32::to_bits));
        // Sorted, not hashed: a million faces hash slowly, and neighbours mostly share a key.
        let mut all: Vec<Key> = faces
            .iter()
            .filter(|f| f.smooth == FLAT)
            .flat_map(|f| [key(f, 0), key(f, 1)])
            .collect();
        all.sort_unstable();
        let uses = all.chunk_by(|a, b| a == b).map(|run| (run[0], run.len()));
        let mut keys: Vec<(Key, usize)> = uses.collect();
        keys.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut slot: HashMap<Key, u32> = HashMap::new();
        let mut bytes = 0;
        for ((texture, lit), _) in keys {
            let (texels, size) = self.texels(texture);
            bytes += size * size * 4;
            if bytes > TABLE_BYTES {
                break;
            }
            let lit = lit.map(f32::from_bits);
            let table = texels.iter().map(|&t| lit_texel(t, &lit)).collect();
            slot.insert((texture, lit.map(f32::to_bits)), self.tables.len() as u32);
            self.tables.push(table);
        }
        let mut last: Option<(Key, u32)> = None;
        for f in faces.iter_mut().filter(|f| f.smooth == FLAT) {
            f.table = [0, 1].map(|side| {
                let k = key(f, side);
                match last {
                    Some((l, t)) if l == k => t,
                    _ => {
                        let t = slot.get(&k).copied().unwrap_or(UNLIT);
                        last = Some((k, t));
                        t
                    }
                }
            });
        }
    }

    /// The texels of texture `k` (a pool layer or, past them, one of the world's images) and its
    /// side in texels.
    #[inline(always)]
    pub fn texels(&self, k: u32) -> (&[[u8; 4]], usize) {
        let layers = self.pool.layers.len();
        match (k as usize).checked_sub(layers) {
            None => (&self.pool.layers[k as usize], TEXTURE_SIZE),
            Some(i) => (&self.images[i].0, self.images[i].1),
        }
    }
}

/// The triangles joined into polygons, with the face that draws each and the smooth faces'
/// tables.
fn polygons_and_faces(
    all: &[Tri],
    light: &Light,
    pool: &TextureSet,
) -> (Vec<Polygon>, Vec<Face>, Vec<Smooth>) {
    let layers = pool.layers.len() as u32;
    let inv_tile = 1.0 / pool.tile_m;
    let mut smooth = vec![];
    let faces: Vec<Face> = all
        .iter()
        .map(|t| face(t, light, layers, inv_tile, &mut smooth))
        .collect();
    let polygons = join(all, &faces);
    let faces = polygons.iter().map(|p| faces[p.first]).collect();
    (polygons, faces, smooth)
}

/// The polygons binned over the world's plan, cells sized for about [`TRIS_PER_CELL`] each.
fn bin(world: &World, cuts: &[Cut]) -> PlanGrid {
    let (w, h) = world.size;
    let cell_m = ((w * h * TRIS_PER_CELL / cuts.len().max(1) as f32).sqrt()).max(MIN_CELL_M);
    let footprints = cuts.iter().map(|c| {
        let (lo, hi) =
            c.v.iter()
                .fold((c.v[0], c.v[0]), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        ((lo.x, lo.y), (hi.x, hi.y), false)
    });
    PlanGrid::over(footprints, world.origin, world.size, cell_m, |i, lo, hi| {
        touches(&cuts[i].v[..cuts[i].n as usize], lo, hi)
    })
}

/// An image at the coarsest side that draws the same texels: an exported box world's images are
/// the pool's 64-texel layers blown up to `IMAGE_SIZE`, whose blocks of 4 x 4 equal texels would
/// otherwise take 16 times the cache. Exact: the texel at u in a side of n / 2^k is the one at u
/// in n, shifted down by k (the scaling by a power of two is exact in floats).
fn coarsest(image: &Texels) -> (Texels, usize) {
    let mut side = IMAGE_SIZE;
    while side > 1 && side.is_multiple_of(2) && uniform_in_blocks(image, IMAGE_SIZE / (side / 2)) {
        side /= 2;
    }
    if side == IMAGE_SIZE {
        return (image.clone(), side);
    }
    let k = IMAGE_SIZE / side;
    let texels = (0..side * side)
        .map(|i| image[(i / side) * k * IMAGE_SIZE + (i % side) * k])
        .collect();
    (texels, side)
}

/// Whether every `k` x `k` block of the image holds one texel.
fn uniform_in_blocks(image: &[[u8; 4]], k: usize) -> bool {
    (0..IMAGE_SIZE * IMAGE_SIZE).all(|i| {
        let (x, y) = (i % IMAGE_SIZE, i / IMAGE_SIZE);
        image[i] == image[(y - y % k) * IMAGE_SIZE + x - x % k]
    })
}

/// Whether the triangle's footprint touches the rectangle [lo, hi]: no axis among the
/// rectangle's and the footprint's edge normals separates them (a vertical triangle's footprint,
/// a segment, included).
fn touches(v: &[Vec3], lo: (f32, f32), hi: (f32, f32)) -> bool {
    let corners = [(lo.0, lo.1), (hi.0, lo.1), (hi.0, hi.1), (lo.0, hi.1)];
    let span = |xs: &mut dyn Iterator<Item = f32>| {
        xs.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        })
    };
    (0..v.len()).all(|k| {
        let (a, b) = (v[k], v[(k + 1) % v.len()]);
        let n = (a.y - b.y, b.x - a.x);
        let along = |p: (f32, f32)| p.0 * n.0 + p.1 * n.1;
        let (tmin, tmax) = span(&mut v.iter().map(|p| along((p.x, p.y))));
        let (rmin, rmax) = span(&mut corners.iter().map(|&p| along(p)));
        rmax >= tmin && rmin <= tmax
    })
}

#[cfg(test)]
mod tests {
    use super::super::faces::Affine;
    use super::*;
    use crate::render::triangles::uv_at;
    use crate::sim::OnImage;

    #[test]
    fn a_triangle_is_listed_where_its_footprint_is_not_where_its_box_is() {
        let v = [
            Vec3::ZERO,
            Vec3::new(4.0, 0.0, 0.0),
            Vec3::new(0.0, 4.0, 0.0),
        ];
        assert!(touches(&v, (0.5, 0.5), (1.5, 1.5)));
        assert!(touches(&v, (1.9, 1.9), (2.1, 2.1)), "on the long edge");
        assert!(!touches(&v, (3.0, 3.0), (4.0, 4.0)), "past the long edge");
        // A vertical triangle's footprint is a segment.
        let wall = [
            Vec3::ZERO,
            Vec3::new(4.0, 4.0, 0.0),
            Vec3::new(0.0, 0.0, 3.0),
        ];
        assert!(touches(&wall, (1.9, 1.9), (2.1, 2.1)));
        assert!(!touches(&wall, (2.5, 0.5), (3.5, 1.5)));
    }

    #[test]
    fn kinds_and_texture_coordinates_are_those_the_oracle_computes() {
        let tri = |v: [Vec3; 3]| Tri {
            image: Some(OnImage {
                index: 0,
                uv: [[0.1, 0.2], [0.9, 0.3], [0.4, 1.7]],
            }),
            ..Tri::new(v, (v[1] - v[0]).cross(v[2] - v[0]).normalize(), 0, [1.0; 3])
        };
        let wall = tri([
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(3.0, 2.0, 0.0),
            Vec3::new(1.0, 1.0, 2.5),
        ]);
        let floor = tri([
            Vec3::new(1.0, 1.0, 0.5),
            Vec3::new(3.0, 2.0, 0.5),
            Vec3::new(0.0, 4.0, 0.5),
        ]);
        let ramp = tri([
            Vec3::new(10.0, 1.0, 0.0),
            Vec3::new(13.0, 2.0, 1.0),
            Vec3::new(9.0, 4.0, 0.2),
        ]);
        let light = Light::MESH_DEFAULT;
        for (t, kind) in [
            (wall, Kind::Vertical),
            (floor, Kind::Horizontal),
            (ramp, Kind::Slanted),
        ] {
            assert_eq!(Kind::of(&t.v, t.normal), kind);
            let f = face(&t, &light, 7, 1.0, &mut vec![]);
            assert_eq!(f.texture, 7, "images come after the pool's layers");
            for (a, b) in [(0.2, 0.3), (0.6, 0.1), (0.05, 0.9), (0.3, 0.3)] {
                let p = t.v[0] + (t.v[1] - t.v[0]) * a + (t.v[2] - t.v[0]) * b;
                let (u, v) = uv_at(&t.v, &t.image.unwrap().uv, p);
                let at = |c: &Affine| c.at + c.grad.dot(p - f.origin);
                assert!(
                    (at(&f.u) - u).abs() < 1e-5 && (at(&f.v) - v).abs() < 1e-5,
                    "{kind:?}"
                );
            }
        }
    }
}
