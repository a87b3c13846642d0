//! Procedural wall textures from seeded recipes (`assets/textures.toml`).
//!
//! Textures are generated, not shipped: a recipe (kind, seed, palette) fully determines the
//! texels, so the pool is reproducible and a user can add families without image files.

use anyhow::{bail, Context, Result};
use serde::Deserialize;

/// Texels per side of every texture.
pub const TEXTURE_SIZE: usize = 64;
const BUILTIN_TEXTURES: &str = include_str!("../../assets/textures.toml");

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TextureKind {
    Wood,
    Metal,
    Marble,
    Concrete,
    Wallpaper,
    Brick,
    Tiles,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Family {
    kind: TextureKind,
    count: usize,
    seed: u64,
    pool: bool,
    palette: [[f32; 3]; 2],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Single {
    kind: TextureKind,
    seed: u64,
    palette: [[f32; 3]; 2],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RecipeFile {
    tile_m: f32,
    family: Vec<Family>,
    floor: Single,
    ceiling: Single,
}

/// All textures of the simulator as layers of one array; layer 0 is the floor, 1 the ceiling.
#[derive(Debug, Clone)]
pub struct TextureSet {
    /// World size of one texture tile in metres.
    pub tile_m: f32,
    /// RGBA8 texels, `TEXTURE_SIZE^2` per layer, row-major.
    pub layers: Vec<Vec<[u8; 4]>>,
    pub names: Vec<String>,
    /// Layers of the shared pool (meta environments draw only from these).
    pub pool: Vec<u32>,
    /// Layers never used by meta environments.
    pub unseen: Vec<u32>,
}

pub const FLOOR_LAYER: u32 = 0;
pub const CEILING_LAYER: u32 = 1;

impl TextureSet {
    pub fn builtin() -> Result<Self> {
        Self::from_toml(BUILTIN_TEXTURES).context("in assets/textures.toml")
    }

    /// The built-in recipes' texture families (their kinds, e.g. "brick"), each once, the
    /// pool's first, with whether the pool has any of it: read without generating a texel,
    /// since env files are checked against them on every library load.
    pub fn builtin_families() -> Result<Vec<(String, bool)>> {
        let file: RecipeFile =
            toml::from_str(BUILTIN_TEXTURES).context("in assets/textures.toml")?;
        let mut out: Vec<(String, bool)> = vec![];
        for pool in [true, false] {
            for fam in file.family.iter().filter(|f| f.pool == pool) {
                let kind = format!("{:?}", fam.kind).to_lowercase();
                if !out.iter().any(|(k, _)| *k == kind) {
                    out.push((kind, pool));
                }
            }
        }
        Ok(out)
    }

    pub fn from_toml(text: &str) -> Result<Self> {
        let file: RecipeFile = toml::from_str(text)?;
        if file.tile_m <= 0.0 {
            bail!("tile_m must be positive");
        }
        let mut set = TextureSet {
            tile_m: file.tile_m,
            layers: vec![],
            names: vec![],
            pool: vec![],
            unseen: vec![],
        };
        for (name, s) in [("floor", &file.floor), ("ceiling", &file.ceiling)] {
            set.layers.push(generate(s.kind, s.seed, s.palette[0]));
            set.names.push(name.to_string());
        }
        for fam in &file.family {
            for k in 0..fam.count {
                let t = (k as f32 + 0.5) / fam.count as f32;
                let base = lerp3(fam.palette[0], fam.palette[1], t);
                let id = set.layers.len() as u32;
                set.layers
                    .push(generate(fam.kind, fam.seed + k as u64, base));
                set.names
                    .push(format!("{:?}-{}", fam.kind, fam.seed + k as u64).to_lowercase());
                if fam.pool {
                    set.pool.push(id)
                } else {
                    set.unseen.push(id)
                }
            }
        }
        if set.pool.is_empty() || set.unseen.is_empty() {
            bail!("need at least one pool and one unseen texture family");
        }
        Ok(set)
    }

    /// The layers of one family among `set` (the pool or the unseen layers).
    pub fn family_layers(&self, set: &[u32], family: &str) -> Vec<u32> {
        set.iter()
            .copied()
            .filter(|&l| family_of(&self.names[l as usize]) == family)
            .collect()
    }

    /// The texel a world-space texture coordinate falls on: repeat addressing, nearest texel.
    /// The GPU shader computes exactly this, so both renderers agree.
    #[inline]
    pub fn texel(&self, layer: u32, u: f32, v: f32) -> [u8; 4] {
        self.layers[layer as usize][texel_index(u / self.tile_m, v / self.tile_m, TEXTURE_SIZE)]
    }
}

/// The family of a layer's name (`brick-12` is a brick).
fn family_of(name: &str) -> &str {
    name.rsplit_once('-').map_or(name, |(kind, _)| kind)
}

/// The texel a coordinate in tiles falls on (textures repeat every tile); |u| < 2^22 tiles.
/// Float operations only, so the renderers' loops run it eight pixels at a time (a float to
/// int `as` saturates, which the compiler does lane by lane).
#[inline(always)]
pub fn texel_coord(u: f32) -> usize {
    texel_of(u, TEXTURE_SIZE)
}

/// [`texel_coord`] on a texture `size` texels wide.
#[inline(always)]
fn texel_of(u: f32, size: usize) -> usize {
    let f = floor((u - floor(u)) * size as f32);
    // 0 <= f <= size is an integer: added to 2^23 it is the mantissa's low bits.
    let i = (f + 8_388_608.0).to_bits().wrapping_sub(0x4B00_0000);
    i.min(size as u32 - 1) as usize
}

/// Texels per side of a world's own images (a mesh part's base-colour texture), resampled to
/// this size at load so that one GPU texture array holds them all. Four times the pool's, so a
/// pool texture written out by `export-mesh` comes back texel for texel.
pub const IMAGE_SIZE: usize = 4 * TEXTURE_SIZE;

/// The texel of an image (`IMAGE_SIZE`^2 RGBA8, row 0 at v = 0) at texture coordinates (u, v):
/// glTF's, 0 to 1 across the image, v downwards, repeating; nearest texel, as the shader does.
#[inline]
pub fn image_texel(texels: &[[u8; 4]], u: f32, v: f32) -> [u8; 4] {
    texels[texel_index(u, v, IMAGE_SIZE)]
}

/// Where the texel at (u, v), in repeats of a texture `size` texels wide, lies among its texels
/// (row after row): the lookup of [`image_texel`] and of [`TextureSet::texel`] in tiles.
#[inline(always)]
pub fn texel_index(u: f32, v: f32, size: usize) -> usize {
    texel_of(v, size) * size + texel_of(u, size)
}

/// `f32::floor` for |x| < 2^22: adding and removing 1.5 * 2^23 rounds to the nearest integer,
/// then one step down if that went up. The same value as floor, without the libm call x86-64's
/// baseline (no SSE4.1 `roundss`) makes of it.
#[inline(always)]
fn floor(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0;
    let r = (x + ROUND) - ROUND;
    if r > x {
        r - 1.0
    } else {
        r
    }
}

#[cfg(test)]
mod texel_tests {
    use super::*;

    #[test]
    fn texel_coord_is_the_floor_of_the_fraction() {
        let mut u = -300.0f32;
        while u < 300.0 {
            for x in [u, u + 1e-6, u - 1e-6, -u] {
                let want = (((x - x.floor()) * TEXTURE_SIZE as f32) as usize).min(TEXTURE_SIZE - 1);
                assert_eq!(texel_coord(x), want, "u = {x}");
            }
            u += 0.0137;
        }
        assert_eq!(floor(-0.5), -1.0);
        assert_eq!(floor(2.5), 2.0);
        assert_eq!(floor(-3.0), -3.0);
    }
}

fn lerp3(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn hash(seed: u64, x: i64, y: i64) -> f32 {
    let mut h = seed
        ^ (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Tileable value noise: lattice of `cells` per side, smooth interpolation.
fn noise(seed: u64, x: f32, y: f32, cells: i64) -> f32 {
    let (fx, fy) = (x * cells as f32, y * cells as f32);
    let (x0, y0) = (fx.floor() as i64, fy.floor() as i64);
    let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let at = |i: i64, j: i64| hash(seed, i.rem_euclid(cells), j.rem_euclid(cells));
    let a = at(x0, y0) + (at(x0 + 1, y0) - at(x0, y0)) * s(tx);
    let b = at(x0, y0 + 1) + (at(x0 + 1, y0 + 1) - at(x0, y0 + 1)) * s(tx);
    a + (b - a) * s(ty)
}

fn fbm(seed: u64, x: f32, y: f32) -> f32 {
    (noise(seed, x, y, 4) * 0.5 + noise(seed + 1, x, y, 8) * 0.3 + noise(seed + 2, x, y, 16) * 0.2)
        .clamp(0.0, 1.0)
}

/// Brightness pattern in [0, ~1.3] per kind; multiplied with the base colour.
fn pattern(kind: TextureKind, seed: u64, x: f32, y: f32) -> (f32, [f32; 3]) {
    use std::f32::consts::TAU;
    let r = hash(seed, 7, 7);
    match kind {
        TextureKind::Wood => {
            let grain = (TAU * (y * (4.0 + 4.0 * r) + 1.5 * fbm(seed, x, y))).sin();
            (
                0.8 + 0.2 * grain + 0.1 * noise(seed + 5, x, y, 32),
                [1.0; 3],
            )
        }
        TextureKind::Metal => {
            let brushed = noise(seed, x * 0.05, y, 64);
            let panel = if (x * 2.0).fract() < 0.03 || (y * 2.0).fract() < 0.03 {
                0.6
            } else {
                1.0
            };
            ((0.85 + 0.25 * brushed) * panel, [1.0; 3])
        }
        TextureKind::Marble => {
            let vein = (TAU * (x * 2.0 + y + 3.0 * fbm(seed, x, y))).sin().abs();
            (0.75 + 0.3 * vein.powf(0.3), [1.0; 3])
        }
        TextureKind::Concrete => (
            0.75 + 0.35 * fbm(seed, x, y)
                + 0.15 * (hash(seed, (x * 64.0) as i64, (y * 64.0) as i64) - 0.5),
            [1.0; 3],
        ),
        TextureKind::Wallpaper => {
            let stripes = ((x * (4.0 + (r * 4.0).floor())).fract() < 0.5) as i32 as f32;
            let dots = {
                let (cx, cy) = ((x * 8.0).fract() - 0.5, (y * 8.0).fract() - 0.5);
                (cx * cx + cy * cy < 0.06) as i32 as f32
            };
            let accent = [1.2 - 0.4 * r, 0.9, 0.7 + 0.5 * r];
            let b = 0.8 + 0.25 * if r < 0.5 { stripes } else { dots };
            (
                b,
                if stripes + dots > 0.0 {
                    accent
                } else {
                    [1.0; 3]
                },
            )
        }
        TextureKind::Brick => {
            let row = (y * 8.0).floor();
            let shift = if row as i64 % 2 == 0 { 0.0 } else { 0.125 };
            let mortar = (y * 8.0).fract() < 0.12 || ((x + shift) * 4.0).fract() < 0.06;
            if mortar {
                (1.4, [0.9, 0.9, 0.9])
            } else {
                (
                    0.8 + 0.3 * hash(seed, ((x + shift) * 4.0) as i64, row as i64)
                        + 0.1 * fbm(seed, x, y),
                    [1.0; 3],
                )
            }
        }
        TextureKind::Tiles => {
            let (i, j) = ((x * 4.0).floor() as i64, (y * 4.0).floor() as i64);
            let grout = (x * 4.0).fract() < 0.06 || (y * 4.0).fract() < 0.06;
            if grout {
                (0.5, [1.0; 3])
            } else if (i + j) % 2 == 0 {
                (1.0, [1.0; 3])
            } else {
                (1.25, [0.8, 0.9, 1.0])
            }
        }
    }
}

fn generate(kind: TextureKind, seed: u64, base: [f32; 3]) -> Vec<[u8; 4]> {
    let n = TEXTURE_SIZE;
    let mut out = Vec::with_capacity(n * n);
    for ty in 0..n {
        for tx in 0..n {
            let (x, y) = ((tx as f32 + 0.5) / n as f32, (ty as f32 + 0.5) / n as f32);
            let (b, tint) = pattern(kind, seed, x, y);
            let c = |k: usize| ((base[k] * b * tint[k]).clamp(0.0, 1.0) * 255.0).round() as u8;
            out.push([c(0), c(1), c(2), 255]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recipes_families_are_the_generated_layers_families() {
        let set = TextureSet::builtin().unwrap();
        let families = TextureSet::builtin_families().unwrap();
        let kinds: Vec<&str> = families.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(
            kinds,
            [
                "wood",
                "metal",
                "marble",
                "concrete",
                "wallpaper",
                "brick",
                "tiles"
            ]
        );
        for (kind, in_pool) in &families {
            assert_eq!(
                !set.family_layers(&set.pool, kind).is_empty(),
                *in_pool,
                "{kind}"
            );
            let all: Vec<u32> = set.pool.iter().chain(&set.unseen).copied().collect();
            assert!(!set.family_layers(&all, kind).is_empty(), "{kind}");
        }
    }

    #[test]
    fn builtin_set_has_40_pool_textures_and_distinct_layers() {
        let set = TextureSet::builtin().unwrap();
        assert_eq!(set.pool.len(), 40);
        assert!(set.unseen.len() >= 10);
        assert_eq!(set.layers.len(), 2 + set.pool.len() + set.unseen.len());
        for w in set.pool.windows(2) {
            assert_ne!(set.layers[w[0] as usize], set.layers[w[1] as usize]);
        }
        // Deterministic: generating twice gives the same texels.
        assert_eq!(TextureSet::builtin().unwrap().layers, set.layers);
    }
}
