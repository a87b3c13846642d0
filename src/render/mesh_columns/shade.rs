//! Shading a column run by run: the rows that show one triangle share its texture, its affine
//! texture coordinates and (flat) its lighting, so a row costs two multiply-adds for its
//! texel's address, one lookup and three products; a smooth triangle's rows also interpolate
//! its normals. The texel addresses go first, then the lookups, so both loops run several rows
//! at a time.

use super::faces::{lit_texel, Affine, FLAT, UNLIT};
use super::scene::Scene;
use crate::render::camera::lit_towards;
use crate::render::column::{run_length, NO_HIT};
use crate::sim::{texel_index, Vec3};

/// The column's view: where it is seen from and its horizontal direction (forward part 1).
pub struct Ray<'a> {
    pub o: Vec3,
    pub along: Vec3,
    pub slope: &'a [f32],
}

/// Colours (RGB in a u32's low bytes) of the rows of one column: `hit` and `best` are each row's
/// triangle and depth; `texel` is scratch of the column's height.
#[inline(always)]
pub fn shade_column(
    scene: &Scene,
    ray: &Ray,
    best: &[f32],
    hit: &[u32],
    colour: &mut [u32],
    texel: &mut [u32],
) {
    let h = hit.len();
    let mut py = 0;
    while py < h {
        let k = hit[py];
        let end = py + run_length(&hit[py..], k);
        let out = &mut colour[py..end];
        if k == NO_HIT {
            out.fill(0);
        } else {
            shade_run(
                scene,
                ray,
                k as usize,
                py,
                &best[py..end],
                out,
                &mut texel[..end - py],
            );
        }
        py = end;
    }
}

/// The rows from `py` that show triangle `k`, at depths `ts`.
#[inline(always)]
fn shade_run(
    scene: &Scene,
    ray: &Ray,
    k: usize,
    py: usize,
    ts: &[f32],
    out: &mut [u32],
    at: &mut [u32],
) {
    let f = &scene.faces[k];
    let slope = &ray.slope[py..][..ts.len()];
    let back = f.normal.dot(ray.along + Vec3::Z * slope[0]) > 0.0;
    let (texels, size) = scene.texels(f.texture);
    let rel = ray.o - f.origin;
    // A coordinate at depth t on the row of slope m: c0 + t (ca + cz m).
    let line = |c: &Affine| {
        (
            c.at + c.grad.dot(rel),
            c.grad.x * ray.along.x + c.grad.y * ray.along.y,
            c.grad.z,
        )
    };
    let ((u0, ua, uz), (v0, va, vz)) = (line(&f.u), line(&f.v));
    for i in 0..ts.len() {
        let (t, m) = (ts[i], slope[i]);
        at[i] = texel_index(u0 + t * (ua + uz * m), v0 + t * (va + vz * m), size) as u32;
    }
    let table = f.table[usize::from(back)];
    if table != UNLIT {
        let lit = &scene.tables[table as usize];
        for (c, &a) in out.iter_mut().zip(at.iter()) {
            *c = lit[a as usize];
        }
        return;
    }
    if f.smooth == FLAT {
        let lit = &f.lit[usize::from(back)];
        for (c, &a) in out.iter_mut().zip(at.iter()) {
            *c = lit_texel(texels[a as usize], lit);
        }
        return;
    }
    let s = &scene.smooth[f.smooth as usize];
    let side = if back { -f.normal } else { f.normal };
    for i in 0..ts.len() {
        let p = rel + (ray.along + Vec3::Z * slope[i]) * ts[i];
        let (b1, b2) = (s.b1.dot(p), s.b2.dot(p));
        let n = (s.n[0] + s.n[1] * b1 + s.n[2] * b2).normalize_or_zero();
        let n = if n.dot(side) < 0.0 { -n } else { n };
        let b = lit_towards(n, scene.sun, &scene.light);
        let lit: [f32; 3] = std::array::from_fn(|c| s.tint[c] * b);
        out[i] = lit_texel(texels[at[i] as usize], &lit);
    }
}
