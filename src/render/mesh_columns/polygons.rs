//! Two triangles that make one flat, convex quad (a wall's, a floor's, a box face's: meshes are
//! written so, one triangle after the other) joined into one polygon, so a column cuts it once:
//! half the cuts in a building of boxes. Only where one face draws both (the same texture,
//! light and texture coordinates), so the picture does not change.

use super::faces::{Affine, Face, FLAT};
use crate::sim::{Tri, Vec3};

/// A triangle, or a convex quad of two (`n` corners, in winding order).
#[derive(Debug, Clone, Copy)]
pub struct Polygon {
    pub v: [Vec3; 4],
    pub n: usize,
    /// The triangle whose face draws it.
    pub first: usize,
}

/// How far texture coordinates of the two halves may differ (in repeats of their texture) and
/// the normals (unit) and plane may, for one face to draw both.
const SAME: f32 = 1e-4;

/// The triangles `tris` (with their `faces`) as polygons, each pair that makes a quad joined.
pub fn join(tris: &[Tri], faces: &[Face]) -> Vec<Polygon> {
    let mut out = Vec::with_capacity(tris.len());
    let mut i = 0;
    while i < tris.len() {
        let quad = (i + 1 < tris.len())
            .then(|| quad(&tris[i], &tris[i + 1], &faces[i], &faces[i + 1]))
            .flatten();
        match quad {
            Some(v) => {
                out.push(Polygon { v, n: 4, first: i });
                i += 2;
            }
            None => {
                let [a, b, c] = tris[i].v;
                out.push(Polygon {
                    v: [a, b, c, c],
                    n: 3,
                    first: i,
                });
                i += 1;
            }
        }
    }
    out
}

/// The convex quad `a` and `b` make, if they share an edge in one plane and one face draws both.
fn quad(a: &Tri, b: &Tri, fa: &Face, fb: &Face) -> Option<[Vec3; 4]> {
    let alike = fa.smooth == FLAT
        && fb.smooth == FLAT
        && fa.texture == fb.texture
        && fa.lit == fb.lit
        && (a.normal - b.normal).length() <= SAME;
    if !alike {
        return None;
    }
    // The edge a[k] -> a[k + 1] that b shares; b's third corner goes between its ends.
    let (k, x) = (0..3).find_map(|k| {
        let (p, q) = (a.v[k], a.v[(k + 1) % 3]);
        if !(b.v.contains(&p) && b.v.contains(&q)) {
            return None;
        }
        let mut rest = b.v.into_iter().filter(|&v| v != p && v != q);
        match (rest.next(), rest.next()) {
            (Some(x), None) => Some((k, x)),
            _ => None,
        }
    })?;
    let q = [a.v[k], x, a.v[(k + 1) % 3], a.v[(k + 2) % 3]];
    let scale = 1.0 + q.iter().map(|v| v.abs().max_element()).fold(0.0, f32::max);
    if a.normal.dot(x - a.v[0]).abs() > SAME * scale {
        return None;
    }
    let convex = (0..4).all(|j| {
        let (p0, p1, p2) = (q[j], q[(j + 1) % 4], q[(j + 2) % 4]);
        (p1 - p0).cross(p2 - p1).dot(a.normal) > 0.0
    });
    let at = |f: &Face, c: &Affine, p: Vec3| c.at + c.grad.dot(p - f.origin);
    let same_map = b.v.iter().all(|&p| {
        (at(fa, &fa.u, p) - at(fb, &fb.u, p)).abs() <= SAME
            && (at(fa, &fa.v, p) - at(fb, &fb.v, p)).abs() <= SAME
    });
    (convex && same_map).then_some(q)
}
