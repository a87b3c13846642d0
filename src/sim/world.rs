//! A world built from an environment: axis-aligned boxes (walls, furniture, floor, ceiling),
//! each with a texture layer, and one parry compound collider over all of them.

use parry3d::math::{Pose, Vec3};
use parry3d::shape::{Compound, SharedShape};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

use super::envfile::{EnvSpec, Light};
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

pub struct World {
    pub name: String,
    pub blocks: Vec<Block>,
    pub light: Light,
    pub height_m: f32,
    /// Horizontal extent of the plan: x in [0, size.0], y in [0, size.1].
    pub size: (f32, f32),
    collider: Compound,
    /// Share of wall texture regions drawn from the unseen set.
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
        let cell_box = |c: usize, r: usize| {
            let y0 = (spec.rows.len() - 1 - r) as f32 * spec.cell_m;
            (
                Vec3::new(c as f32 * spec.cell_m, y0, 0.0),
                Vec3::new((c + 1) as f32 * spec.cell_m, y0 + spec.cell_m, height),
            )
        };

        let mut blocks = vec![
            Block {
                min: Vec3::new(0.0, 0.0, -SLAB_M),
                max: Vec3::new(w, h, 0.0),
                layer: FLOOR_LAYER,
                kind: BlockKind::Floor,
            },
            Block {
                min: Vec3::new(0.0, 0.0, height),
                max: Vec3::new(w, h, height + SLAB_M),
                layer: CEILING_LAYER,
                kind: BlockKind::Ceiling,
            },
        ];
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
        World {
            name: spec.name.clone(),
            blocks,
            light: spec.light.clone(),
            height_m: height,
            size: (w, h),
            collider: Compound::new(shapes),
            unseen_share: regions.unseen_share,
        }
    }

    pub fn collider(&self) -> &Compound {
        &self.collider
    }

    pub fn wall_count(&self) -> usize {
        self.blocks
            .iter()
            .filter(|b| b.kind == BlockKind::Wall)
            .count()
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
