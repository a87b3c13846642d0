//! Worlds as triangles: every box's faces and every mesh's triangles in one list, for the mesh
//! renderers, `export-mesh` and the tests; and the ray-triangle test the oracle uses.

use crate::render::camera::AXIS_NORMALS;
use crate::sim::{Block, Tri, Vec3, World};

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
            out.push(Tri {
                v,
                normal: n,
                layer: b.layer,
                tint: [1.0; 3],
            });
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
