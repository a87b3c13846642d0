//! Worlds as triangles: every box's faces and every mesh's triangles in one list, for the mesh
//! renderers, `export-mesh` and the tests; and the ray-triangle test the oracle uses.

use crate::render::camera::{face_uv, AXIS_NORMALS};
use crate::sim::mesh::Texels;
use crate::sim::{image_texel, Block, TextureSet, Tri, Vec3, World};

/// Every triangle of a world, the boxes' first.
pub fn world_triangles(world: &World) -> Vec<Tri> {
    let mut out = Vec::with_capacity(world.blocks.len() * 12 + world.triangles.len());
    for b in &world.blocks {
        box_triangles(b, &mut out);
    }
    out.extend_from_slice(&world.triangles);
    out
}

/// A box's six faces as two triangles each, wound counter-clockwise seen from outside.
pub fn box_triangles(b: &Block, out: &mut Vec<Tri>) {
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
        for v in [t1, t2] {
            out.push(Tri::new(v, n, b.layer, [1.0; 3]));
        }
    }
}

/// A triangle ready for ray tests: a vertex and two edges.
#[derive(Debug, Clone, Copy)]
pub struct Prepared {
    pub a: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
}

impl Prepared {
    pub fn new(v: &[Vec3; 3]) -> Self {
        Prepared {
            a: v[0],
            e1: v[1] - v[0],
            e2: v[2] - v[0],
        }
    }

    /// The ray's distance to the triangle if it meets it within [near, far) (Moller-Trumbore;
    /// both faces count).
    #[inline]
    pub fn hit(&self, o: Vec3, d: Vec3, near: f32, far: f32) -> Option<f32> {
        let p = d.cross(self.e2);
        let det = self.e1.dot(p);
        if det.abs() < 1e-12 {
            return None;
        }
        let inv = 1.0 / det;
        let s = o - self.a;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(self.e1);
        let v = d.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let t = self.e2.dot(q) * inv;
        (t >= near && t < far).then_some(t)
    }
}

/// The barycentric weights of `v[1]` and `v[2]` at the point `p` (of the nearest point in the
/// triangle's plane); `v[0]`'s is one less both.
#[inline]
pub(super) fn barycentric(v: &[Vec3; 3], p: Vec3) -> (f32, f32) {
    let (e1, e2, w) = (v[1] - v[0], v[2] - v[0], p - v[0]);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (w1, w2) = (w.dot(e1), w.dot(e2));
    let den = d11 * d22 - d12 * d12;
    if den <= 0.0 {
        return (0.0, 0.0);
    }
    ((d22 * w1 - d12 * w2) / den, (d11 * w2 - d12 * w1) / den)
}

/// The texture coordinates at the point `p` of the triangle `v`, whose vertices have `uv`.
#[inline]
pub fn uv_at(v: &[Vec3; 3], uv: &[[f32; 2]; 3], p: Vec3) -> (f32, f32) {
    let (b1, b2) = barycentric(v, p);
    let at = |c: usize| uv[0][c] + b1 * (uv[1][c] - uv[0][c]) + b2 * (uv[2][c] - uv[0][c]);
    (at(0), at(1))
}

/// The normal a triangle is lit by at its point `p`, on the side of `side` (its face normal
/// turned to the camera): its vertex normals interpolated there, or `side` if it is flat.
#[inline]
pub fn shading_normal(t: &Tri, p: Vec3, side: Vec3) -> Vec3 {
    let Some(n) = t.smooth else {
        return side;
    };
    let (b1, b2) = barycentric(&t.v, p);
    let s = (n[0] + (n[1] - n[0]) * b1 + (n[2] - n[0]) * b2).normalize_or_zero();
    if s.dot(side) < 0.0 {
        -s
    } else {
        s
    }
}

/// The texel a triangle shows at its point `p`: from its own image at its texture coordinates
/// there, else from its pool layer at world-space coordinates. `images` are its world's.
#[inline]
pub fn albedo(textures: &TextureSet, images: &[Texels], t: &Tri, p: Vec3) -> [u8; 4] {
    match t.image {
        Some(im) => {
            let (u, v) = uv_at(&t.v, &im.uv, p);
            image_texel(&images[im.index as usize], u, v)
        }
        None => {
            let (u, v) = face_uv(p, t.normal);
            textures.texel(t.layer, u, v)
        }
    }
}
