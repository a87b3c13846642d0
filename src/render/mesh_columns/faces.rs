//! What shading reads of a polygon where a pixel shows it, made once per scene: its texture
//! coordinates and, where it is shaded smooth, its barycentric weights as affine functions of
//! the point it is seen at (a few multiply-adds a pixel instead of a projection onto its plane),
//! and its lighting per side.

use crate::render::camera::{brightness, face_uv};
use crate::render::triangles::{barycentric, uv_at};
use crate::sim::{Light, Tri, Vec3};

/// An affine function of a point: its value at a triangle's first vertex and its gradient.
#[derive(Debug, Clone, Copy)]
pub struct Affine {
    pub at: f32,
    pub grad: Vec3,
}

impl Affine {
    /// The two coordinates of `f` (affine in its argument) measured from `origin`: by
    /// differences over unit steps, `f` called four times.
    fn pair(origin: Vec3, f: impl Fn(Vec3) -> (f32, f32)) -> (Affine, Affine) {
        let at = f(origin);
        let [x, y, z] = [Vec3::X, Vec3::Y, Vec3::Z].map(|step| f(origin + step));
        (
            Affine {
                at: at.0,
                grad: Vec3::new(x.0 - at.0, y.0 - at.0, z.0 - at.0),
            },
            Affine {
                at: at.1,
                grad: Vec3::new(x.1 - at.1, y.1 - at.1, z.1 - at.1),
            },
        )
    }
}

/// What shading reads of a triangle where a pixel shows it.
#[derive(Debug, Clone, Copy)]
pub struct Face {
    /// Its first vertex: where `u`, `v` and the smooth weights are measured from.
    pub origin: Vec3,
    /// Texture coordinates, in repeats of its texture (the pool's tiles or its image).
    pub u: Affine,
    pub v: Affine,
    pub normal: Vec3,
    /// Per side (its normal's, then the other): its material's and the light's colours times the
    /// Lambert and ambient terms, over 255, which a texel's channels are multiplied by.
    pub lit: [[f32; 3]; 2],
    /// Into [`Scene::texels`]: a pool layer, then the world's own images.
    pub texture: u32,
    /// Into [`Scene::smooth`], or [`FLAT`].
    pub smooth: u32,
    /// Per side: into [`Scene::tables`], its texture with `lit` applied, or [`UNLIT`] where
    /// the tables' budget ran out (or it is smooth) and each texel is lit as it is drawn.
    pub table: [u32; 2],
}

pub const UNLIT: u32 = u32::MAX;

pub const FLAT: u32 = u32::MAX;

/// A triangle shaded by its vertex normals, interpolated by its barycentric weights.
#[derive(Debug, Clone, Copy)]
pub struct Smooth {
    /// The weights of its second and third vertices (zero at its first).
    pub b1: Vec3,
    pub b2: Vec3,
    /// Its first vertex's normal, and the other two's less that one.
    pub n: [Vec3; 3],
    /// Its material's colour times the light's, over 255.
    pub tint: [f32; 3],
}

/// What a texel's channels of a triangle tinted `tint` are multiplied by where it is lit by
/// `normal`.
pub fn lit_by(tint: [f32; 3], normal: Vec3, light: &Light) -> [f32; 3] {
    let b = brightness(normal, light);
    std::array::from_fn(|c| tint[c] * light.tint[c] * b / 255.0)
}

pub fn face(t: &Tri, light: &Light, layers: u32, inv_tile: f32, smooth: &mut Vec<Smooth>) -> Face {
    let origin = t.v[0];
    let ((u, v), texture) = match t.image {
        Some(im) => (
            Affine::pair(origin, |p| uv_at(&t.v, &im.uv, p)),
            layers + im.index,
        ),
        None => (
            Affine::pair(origin, |p| {
                let (u, v) = face_uv(p, t.normal);
                (u * inv_tile, v * inv_tile)
            }),
            t.layer,
        ),
    };
    let smooth_at = match t.smooth {
        None => FLAT,
        Some(n) => {
            let (b1, b2) = Affine::pair(origin, |p| barycentric(&t.v, p));
            smooth.push(Smooth {
                b1: b1.grad,
                b2: b2.grad,
                n: [n[0], n[1] - n[0], n[2] - n[0]],
                tint: std::array::from_fn(|c| t.tint[c] * light.tint[c] / 255.0),
            });
            (smooth.len() - 1) as u32
        }
    };
    Face {
        origin,
        u,
        v,
        normal: t.normal,
        lit: [t.normal, -t.normal].map(|n| lit_by(t.tint, n, light)),
        texture,
        smooth: smooth_at,
        table: [UNLIT; 2],
    }
}

/// A texel times its light, as `shade` rounds it (adding a half: `round` is a libm call), in a
/// u32's low bytes.
#[inline(always)]
pub fn lit_texel(texel: [u8; 4], lit: &[f32; 3]) -> u32 {
    let ch = |c: usize| ((texel[c] as f32 * lit[c]).clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    u32::from_le_bytes([ch(0), ch(1), ch(2), 0])
}
