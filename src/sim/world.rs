//! A world built from an environment: axis-aligned boxes (walls, furniture, floor, ceiling)
//! and the triangles of its meshes, each with a texture layer; one parry compound collider over
//! the boxes and one triangle mesh over the triangles (parry cannot nest the second in the first).

use parry3d::math::{Pose, Vec3};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::{Compound, Shape, SharedShape, TriMesh};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

use super::envfile::{EnvSpec, Light};
use super::mesh::Texels;
use super::texture::{TextureSet, CEILING_LAYER, FLOOR_LAYER};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockKind {
    Wall,
    Furniture,
    Floor,
    Ceiling,
}

/// One axis-aligned box of the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    pub min: Vec3,
    pub max: Vec3,
    pub layer: u32,
    pub kind: BlockKind,
}

/// One triangle of a mesh: its vertices, its unit normal by their winding (meshes are drawn
/// from both sides), its texture layer and its material's colour, which multiplies the texels
/// (glTF's base colour factor times its texture; 1 for the boxes' faces).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tri {
    pub v: [Vec3; 3],
    pub normal: Vec3,
    pub layer: u32,
    pub tint: [f32; 3],
    /// Where its part has an image of its own: drawn from that, not from `layer`.
    pub image: Option<OnImage>,
    /// Where its part has vertex normals: those of its vertices, which its shading interpolates
    /// (else it is shaded flat, by `normal`).
    pub smooth: Option<[Vec3; 3]>,
}

/// A triangle's place on one of its world's own images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnImage {
    /// Into [`World::images`].
    pub index: u32,
    /// Each vertex's texture coordinates: glTF's, 0 to 1 across the image, v downwards.
    pub uv: [[f32; 2]; 3],
}

impl Tri {
    /// A triangle drawn with the pool texture `layer`.
    pub fn new(v: [Vec3; 3], normal: Vec3, layer: u32, tint: [f32; 3]) -> Self {
        Tri {
            v,
            normal,
            layer,
            tint,
            image: None,
            smooth: None,
        }
    }
}

pub struct World {
    pub name: String,
    pub blocks: Vec<Block>,
    pub triangles: Vec<Tri>,
    /// The meshes' own images (`IMAGE_SIZE`^2 texels each), which triangles name by index.
    pub images: Vec<Texels>,
    pub light: Light,
    pub height_m: f32,
    /// Horizontal extent of the plan: x in [origin.0, origin.0 + size.0], and so for y.
    pub size: (f32, f32),
    pub origin: (f32, f32),
    /// None without boxes (parry's compound needs one) or without triangles.
    collider: Option<Compound>,
    mesh_collider: Option<TriMesh>,
    /// Share of wall texture regions drawn from the unseen set (of its triangles' area, in a
    /// world of meshes alone).
    pub unseen_share: f32,
}

const SLAB_M: f32 = 0.2;

impl World {
    pub fn build(spec: &EnvSpec, textures: &TextureSet) -> World {
        let (w, h) = spec.extent();
        let height = spec.height_m;
        let mut rng = rand::rngs::StdRng::seed_from_u64(spec.texture_seed);
        let regions = region_layers(spec, textures, &mut rng);
        let region_of = |c: usize, r: usize| {
            (r / spec.texture_region_cells) * regions.cols + c / spec.texture_region_cells
        };
        let (ox, oy) = spec.origin;
        let cell_box = |c: usize, r: usize| {
            let y0 = oy + (spec.rows.len() - 1 - r) as f32 * spec.cell_m;
            (
                Vec3::new(ox + c as f32 * spec.cell_m, y0, 0.0),
                Vec3::new(ox + (c + 1) as f32 * spec.cell_m, y0 + spec.cell_m, height),
            )
        };

        let slabs = [
            Block {
                min: Vec3::new(ox, oy, -SLAB_M),
                max: Vec3::new(ox + w, oy + h, 0.0),
                layer: FLOOR_LAYER,
                kind: BlockKind::Floor,
            },
            Block {
                min: Vec3::new(ox, oy, height),
                max: Vec3::new(ox + w, oy + h, height + SLAB_M),
                layer: CEILING_LAYER,
                kind: BlockKind::Ceiling,
            },
        ];
        let mut blocks = if spec.has_map { slabs.to_vec() } else { vec![] };
        blocks.extend(merged_walls(
            spec,
            &|c, r| regions.layers[region_of(c, r)],
            &cell_box,
        ));
        for (r, row) in spec.rows.iter().enumerate() {
            for (c, ch) in row.iter().enumerate() {
                if let Some(f) = spec.legend.get(ch) {
                    let (lo, hi) = cell_box(c, r);
                    let i = f.inset_m;
                    blocks.push(Block {
                        min: Vec3::new(lo.x + i, lo.y + i, f.bottom_m.max(0.0)),
                        max: Vec3::new(hi.x - i, hi.y - i, f.top_m.min(height)),
                        layer: textures.pool[rng.random_range(0..textures.pool.len())],
                        kind: BlockKind::Furniture,
                    });
                }
            }
        }
        for b in &spec.blocks {
            blocks.push(Block {
                min: Vec3::from(b.min),
                max: Vec3::from(b.max),
                layer: textures.pool[rng.random_range(0..textures.pool.len())],
                kind: BlockKind::Furniture,
            });
        }
        let blocks_empty = blocks.is_empty();
        let shapes = blocks
            .iter()
            .map(|b| {
                let half = (b.max - b.min) * 0.5;
                (
                    Pose::from_translation(b.min + half),
                    SharedShape::cuboid(half.x, half.y, half.z),
                )
            })
            .collect();
        let (triangles, images) = mesh_triangles(spec, textures);
        let mesh_collider = mesh_collider(&triangles);
        // A world of meshes alone has no wall regions: the share is of its triangles' area.
        let unseen_share = if spec.has_map {
            regions.unseen_share
        } else {
            let (mut unseen, mut all) = (0.0f32, 0.0f32);
            for t in &triangles {
                let area = 0.5 * (t.v[1] - t.v[0]).cross(t.v[2] - t.v[0]).length();
                all += area;
                if t.image.is_none() && textures.unseen.contains(&t.layer) {
                    unseen += area;
                }
            }
            unseen / all.max(f32::MIN_POSITIVE)
        };
        World {
            name: spec.name.clone(),
            blocks,
            triangles,
            images,
            light: spec.light.clone(),
            height_m: height,
            size: (w, h),
            origin: spec.origin,
            collider: (!blocks_empty).then(|| Compound::new(shapes)),
            mesh_collider,
            unseen_share,
        }
    }

    /// What a drone can hit: the boxes' compound, then the meshes' triangles if there are any.
    pub fn colliders(&self) -> impl Iterator<Item = &dyn Shape> {
        let boxes = self.collider.as_ref().map(|c| c as &dyn Shape);
        boxes
            .into_iter()
            .chain(self.mesh_collider.as_ref().map(|m| m as &dyn Shape))
    }

    /// Whether level rays from `p` in eight directions, and rays straight up and down, all hit
    /// something, and no ray a mesh's back face first: `p` is inside the building and not inside
    /// a solid mesh (see [`super::Inside::Rays`]). Meshes wind their triangles counter-clockwise
    /// seen from the free side.
    pub fn encloses(&self, p: Vec3) -> bool {
        let front_hit = |dir: Vec3| {
            let ray = Ray::new(p, dir);
            let boxes = self
                .collider
                .as_ref()
                .and_then(|c| c.cast_local_ray(&ray, f32::MAX, true));
            let mesh = self
                .mesh_collider
                .as_ref()
                .and_then(|m| m.cast_local_ray_and_get_normal(&ray, f32::MAX, false));
            match (boxes, mesh) {
                (Some(b), Some(m)) if b <= m.time_of_impact => true,
                (_, Some(m)) => {
                    let tri = &self.triangles[m.subshape as usize];
                    // parry turns the normal to face the ray's origin.
                    m.normal.dot(tri.normal) > 0.0
                }
                (b, None) => b.is_some(),
            }
        };
        let level = (0..8).all(|k| {
            let (s, c) = (k as f32 * std::f32::consts::FRAC_PI_4).sin_cos();
            front_hit(Vec3::new(c, s, 0.0))
        });
        level && front_hit(Vec3::Z) && front_hit(Vec3::NEG_Z)
    }

    pub fn wall_count(&self) -> usize {
        self.blocks
            .iter()
            .filter(|b| b.kind == BlockKind::Wall)
            .count()
    }
}

/// The meshes' triangles with a texture layer per part: of the family the entry's `part_textures`
/// or `texture` names, else drawn from the pool, and in a test environment from the unseen set at its `unseen_fraction`.
/// A stream of their own, so the boxes' layers are those of the same world without meshes.
/// Parts with an image of their own draw it instead (a layer is drawn for them all the same, so
/// the other parts' layers do not depend on which files have images); the images, each once.
fn mesh_triangles(spec: &EnvSpec, textures: &TextureSet) -> (Vec<Tri>, Vec<Texels>) {
    let mut images: Vec<Texels> = vec![];
    let mut rng = rand::rngs::StdRng::seed_from_u64(spec.texture_seed ^ MESH_STREAM);
    let mut out = Vec::with_capacity(spec.meshes.iter().map(|m| m.triangles.len()).sum());
    for m in &spec.meshes {
        let layers: Vec<u32> = m
            .part_names
            .iter()
            .map(|name| {
                let unseen = rng.random::<f32>() < spec.unseen_fraction;
                let (mut first, mut second) = (textures.pool.clone(), textures.unseen.clone());
                let family = m.entry.part_textures.get(name).or(m.entry.texture.as_ref());
                if let Some(f) = family {
                    // A named family in the set drawn, else in the other (it may be in one only).
                    first = textures.family_layers(&first, f);
                    second = textures.family_layers(&second, f);
                }
                if unseen || first.is_empty() {
                    std::mem::swap(&mut first, &mut second);
                }
                if first.is_empty() {
                    first = second;
                }
                first[rng.random_range(0..first.len())]
            })
            .collect();
        let index: Vec<Option<u32>> = m
            .part_images
            .iter()
            .map(|img| {
                img.as_ref().map(|img| {
                    match images.iter().position(|i| std::sync::Arc::ptr_eq(i, img)) {
                        Some(k) => k as u32,
                        None => {
                            images.push(img.clone());
                            images.len() as u32 - 1
                        }
                    }
                })
            })
            .collect();
        for (k, (t, &part)) in m.triangles.iter().zip(m.part_of.iter()).enumerate() {
            let mut tri = Tri::new(
                *t,
                (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero(),
                layers[part as usize],
                m.part_colours[part as usize],
            );
            tri.image = index[part as usize].map(|index| OnImage {
                index,
                uv: m.uvs.get(k).copied().unwrap_or_default(),
            });
            tri.smooth = m.normals.get(k).copied().flatten();
            out.push(tri);
        }
    }
    (out, images)
}

const MESH_STREAM: u64 = 0x3E54_0000_0000_0001;

fn mesh_collider(triangles: &[Tri]) -> Option<TriMesh> {
    if triangles.is_empty() {
        return None;
    }
    let vertices: Vec<Vec3> = triangles.iter().flat_map(|t| t.v).collect();
    let indices = (0..triangles.len() as u32)
        .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
        .collect();
    // Degenerate triangles were dropped at load, so this cannot fail; a world without a
    // collider for its meshes would let the drone through walls, so say it loudly if it does.
    match TriMesh::new(vertices, indices) {
        Ok(m) => Some(m),
        Err(e) => panic!("the meshes' collider: {e}"),
    }
}

struct Regions {
    cols: usize,
    layers: Vec<u32>,
    unseen_share: f32,
}

/// Texture per region of `texture_region_cells`^2 cells; exactly round(fraction * regions) of
/// them (chosen by the seed) draw from the unseen set, so the mix is what the file says.
fn region_layers(spec: &EnvSpec, textures: &TextureSet, rng: &mut rand::rngs::StdRng) -> Regions {
    let n = spec.texture_region_cells;
    let cols = spec.cols().div_ceil(n);
    let count = cols * spec.rows.len().div_ceil(n);
    let unseen_n = (spec.unseen_fraction * count as f32).round() as usize;
    let mut order: Vec<usize> = (0..count).collect();
    order.shuffle(rng);
    let mut layers = vec![0; count];
    for (k, &region) in order.iter().enumerate() {
        let set = if k < unseen_n {
            &textures.unseen
        } else {
            &textures.pool
        };
        layers[region] = set[rng.random_range(0..set.len())];
    }
    Regions {
        cols,
        layers,
        unseen_share: unseen_n as f32 / count.max(1) as f32,
    }
}

/// Wall cells merged into boxes: horizontal runs within a row and texture, then runs with the
/// same span stacked over consecutive rows. Fewer boxes make both renderers faster.
fn merged_walls(
    spec: &EnvSpec,
    layer_at: &dyn Fn(usize, usize) -> u32,
    cell_box: &dyn Fn(usize, usize) -> (Vec3, Vec3),
) -> Vec<Block> {
    let mut runs: Vec<(usize, usize, usize, usize, u32)> = vec![]; // (c0, c1, r0, r1, layer), inclusive
    for (r, row) in spec.rows.iter().enumerate() {
        let mut c = 0;
        while c < row.len() {
            if row[c] != '#' {
                c += 1;
                continue;
            }
            let layer = layer_at(c, r);
            let start = c;
            while c + 1 < row.len() && row[c + 1] == '#' && layer_at(c + 1, r) == layer {
                c += 1;
            }
            match runs
                .iter_mut()
                .find(|q| q.0 == start && q.1 == c && q.3 + 1 == r && q.4 == layer)
            {
                Some(q) => q.3 = r,
                None => runs.push((start, c, r, r, layer)),
            }
            c += 1;
        }
    }
    runs.into_iter()
        .map(|(c0, c1, r0, r1, layer)| {
            let (lo_a, hi_a) = cell_box(c0, r1);
            let (lo_b, hi_b) = cell_box(c1, r0);
            Block {
                min: lo_a.min(lo_b),
                max: hi_a.max(hi_b),
                layer,
                kind: BlockKind::Wall,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::envfile::parse_env;

    pub(crate) fn corridor() -> EnvSpec {
        parse_env(
            "corridor.toml",
            r#"name = "corridor"
role = "meta"
cell_m = 1.0
height_m = 3.0
texture_seed = 3
light = { ambient = 0.4, sun = [0.3, 0.2, 1.0], intensity = 0.6, tint = [1.0, 1.0, 1.0] }
map = '''
############
#..........#
#..........#
############
'''
[[start]]
x = 1.5
y = 2.0
yaw_deg = 0.0
"#,
        )
        .unwrap()
    }

    #[test]
    fn walls_merge_into_few_boxes() {
        let tex = TextureSet::builtin().unwrap();
        let world = World::build(&corridor(), &tex);
        // 12 + 12 + 2 + 2 wall cells become at most a handful of boxes (texture regions split them).
        assert!(world.wall_count() <= 8, "{} walls", world.wall_count());
        let cells: f32 = world
            .blocks
            .iter()
            .filter(|b| b.kind == BlockKind::Wall)
            .map(|b| (b.max.x - b.min.x) * (b.max.y - b.min.y))
            .sum();
        assert_eq!(cells, 28.0);
    }
}
