//! One image column's vertical plane, and the triangles it cuts: each cut is a segment in the
//! plane (depth along the view, height above the camera), and every row whose ray crosses the
//! segment keeps its depth where it is the nearest yet. A vertical triangle's segment has one
//! depth and a horizontal one's one height, so their rows need no division; the loops are
//! branch-free over equal slices, which the compiler runs several rows at a time.

use super::scene::{Cut, Kind};
use crate::sim::Vec3;

pub struct Column<'a> {
    pub o: Vec3,
    /// Horizontal, across the column's direction (whose forward component is 1).
    pub across: Vec3,
    pub forward: Vec3,
    pub near: f32,
    pub tan_v: f32,
    /// Per image row, top first: the ray's vertical component and its inverse.
    pub slope: &'a [f32],
    pub inv_slope: &'a [f32],
}

impl Column<'_> {
    /// Cuts polygon `id`: the rows whose ray meets it nearer than `best` take its depth and id.
    /// No row's `best` is beyond `done`.
    #[inline(always)]
    pub fn take(&self, cut: &Cut, id: u32, done: f32, best: &mut [f32], hit: &mut [u32]) {
        let (t, corners) = (&cut.v, cut.n as usize);
        if cut.front.dot(t[0] - self.o) > 0.0 {
            return;
        }
        // Measured from the camera, not as v . across - o . across: a wall's edge drawn as two
        // vertices an ulp apart must fall on one side, or the column cuts the wall short.
        // A triangle's fourth corner repeats its third, so its side never differs.
        let d = t.map(|v| (v - self.o).dot(self.across));
        let side = d.map(|x| x >= 0.0);
        if side[0] == side[1] && side[1] == side[2] && side[2] == side[3] {
            return;
        }
        // The two edges that cross the plane (a convex polygon has two), each a point (depth,
        // height above the camera).
        let mut ends = [(0.0f32, 0.0f32); 2];
        let mut n = 0;
        for a in 0..corners {
            let b = if a + 1 == corners { 0 } else { a + 1 };
            if side[a] != side[b] && n < 2 {
                let f = d[a] / (d[a] - d[b]);
                let p = t[a] + (t[b] - t[a]) * f;
                ends[n] = ((p - self.o).dot(self.forward), p.z - self.o.z);
                n += 1;
            }
        }
        if n < 2 {
            return;
        }
        let [(mut sa, mut za), (mut sb, mut zb)] = ends;
        // Only what lies in front of the near plane, and nearer than some row's hit.
        if (sa < self.near && sb < self.near) || (sa > done && sb > done) {
            return;
        }
        if sa < self.near || sb < self.near {
            let f = (self.near - sa) / (sb - sa);
            let (sn, zn) = (self.near, za + (zb - za) * f);
            if sa < self.near {
                (sa, za) = (sn, zn);
            } else {
                (sb, zb) = (sn, zn);
            }
        }
        let (ma, mb) = (za / sa, zb / sb);
        let (lo, hi) = if ma < mb { (ma, mb) } else { (mb, ma) };
        // Rows run from the top (largest slope) down; row py has slope (1 - 2 (py + .5) / h) tan_v.
        let h = self.slope.len();
        let row_of = |m: f32| (1.0 - m / self.tan_v) * h as f32 * 0.5 - 0.5;
        let first = row_of(hi).ceil().max(0.0);
        let last = row_of(lo).floor().min(h as f32 - 1.0);
        // A NaN (a segment at the camera's height and depth) draws nothing either.
        if last < first || (last - first).is_nan() {
            return;
        }
        let (first, n) = (first as usize, (last - first) as usize + 1);
        let slope = &self.slope[first..][..n];
        let (best, hit) = (&mut best[first..][..n], &mut hit[first..][..n]);
        match cut.kind {
            Kind::Vertical => {
                // Both ends lie at one depth but for rounding; the nearer stands for it.
                let depth = sa.min(sb);
                for i in 0..n {
                    let m = slope[i];
                    keep(&mut best[i], &mut hit[i], depth, (m >= lo) & (m <= hi), id);
                }
            }
            Kind::Horizontal => {
                let inv = &self.inv_slope[first..][..n];
                for i in 0..n {
                    let m = slope[i];
                    let depth = za * inv[i];
                    let ok = (m >= lo) & (m <= hi) & (depth >= self.near);
                    keep(&mut best[i], &mut hit[i], depth, ok, id);
                }
            }
            Kind::Slanted => {
                let (ds, dz) = (sb - sa, zb - za);
                for i in 0..n {
                    let m = slope[i];
                    // Where z = m s along the segment.
                    let den = dz - m * ds;
                    let u = if den != 0.0 {
                        ((m * sa - za) / den).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let depth = sa + u * ds;
                    let ok = (m >= lo) & (m <= hi) & (depth >= self.near);
                    keep(&mut best[i], &mut hit[i], depth, ok, id);
                }
            }
        }
    }
}

/// A row keeps `depth` and `id` where `ok` and nearer than what it has: by masks, no branch.
#[inline(always)]
fn keep(best: &mut f32, hit: &mut u32, depth: f32, ok: bool, id: u32) {
    let mask = u32::from(ok & (depth < *best)).wrapping_neg();
    *best = f32::from_bits(depth.to_bits() & mask | best.to_bits() & !mask);
    *hit = id & mask | *hit & !mask;
}
