//! A uniform grid over the floor plan: which boxes (or triangles) stand over each cell, and the
//! cells a horizontal ray crosses in order of distance (Amanatides-Woo). The column renderers
//! ask it for what is near a column's ray first, so a wall in front ends the walk.

use rayon::prelude::*;

use crate::sim::{Block, BlockKind};

/// Side of a grid cell in metres: the library's plan cell (0.5 m measured the same).
const CELL_M: f32 = 1.0;
/// Boxes are listed in every cell their footprint touches, widened by this much, so a ray
/// through a cell corner still meets a box that touches the corner.
const WIDEN_M: f32 = 1e-3;

/// An item's footprint on the plan: min and max corners, and whether every ray tests it anyway.
pub type Footprint = ((f32, f32), (f32, f32), bool);

/// Footprints per job when the grid is built on rayon's threads (a grid of fewer is built on
/// the caller's).
const CHUNK: usize = 1 << 14;

pub struct PlanGrid {
    /// The plan's south-west corner and the side of a cell.
    origin: (f32, f32),
    cell_m: f32,
    cols: usize,
    rows: usize,
    /// Cell (c, r) holds `ids[starts[r * cols + c]..starts[r * cols + c + 1]]`.
    starts: Vec<u32>,
    ids: Vec<u32>,
    /// Boxes tested for every column: floor, ceiling, anything over a large share of the plan
    /// or outside it.
    always: Vec<u32>,
}

impl PlanGrid {
    pub fn new(blocks: &[Block], size: (f32, f32)) -> Self {
        let footprints = blocks.iter().map(|b| {
            let plane = matches!(b.kind, BlockKind::Floor | BlockKind::Ceiling);
            ((b.min.x, b.min.y), (b.max.x, b.max.y), plane)
        });
        Self::over(footprints, (0.0, 0.0), size, CELL_M, |_, _, _| true)
    }

    /// The grid over items given by their footprints (min, max, and whether to test it for
    /// every ray anyway), on a plan of `size` from `origin`, in cells of `cell_m`. An item is
    /// listed in the cells of its footprint that `covers(item, cell_min, cell_max)` (the cell
    /// widened, in world coordinates) says it touches.
    pub fn over(
        footprints: impl Iterator<Item = Footprint>,
        origin: (f32, f32),
        size: (f32, f32),
        cell_m: f32,
        covers: impl Fn(usize, (f32, f32), (f32, f32)) -> bool + Sync,
    ) -> Self {
        let cols = ((size.0 / cell_m).ceil() as usize).max(1);
        let rows = ((size.1 / cell_m).ceil() as usize).max(1);
        let footprints: Vec<Footprint> = footprints.collect();
        // (cell, item) pairs, then sorted by cell by counting: one pass, no list per cell. A
        // million triangles' pairs take a fifth of a second, so chunks of them go to rayon's
        // threads (in order, so the grid is the same on any number of them).
        let place = |first: usize, chunk: &[Footprint]| {
            let mut pairs: Vec<(u32, u32)> = vec![];
            let mut always = vec![];
            for (i, &(min, max, everywhere)) in (first..).zip(chunk) {
                let (min, max) = (
                    (min.0 - origin.0, min.1 - origin.1),
                    (max.0 - origin.0, max.1 - origin.1),
                );
                let span = |lo: f32, hi: f32, n: usize| {
                    let a = ((lo - WIDEN_M) / cell_m).floor().max(0.0) as usize;
                    let z = ((hi + WIDEN_M) / cell_m).floor();
                    (z >= 0.0 && a < n).then(|| (a, (z as usize).min(n - 1)))
                };
                let (Some((c0, c1)), Some((r0, r1))) =
                    (span(min.0, max.0, cols), span(min.1, max.1, rows))
                else {
                    always.push(i as u32);
                    continue;
                };
                let inside = min.0 >= 0.0 && min.1 >= 0.0 && max.0 <= size.0 && max.1 <= size.1;
                let big = (c1 - c0 + 1) * (r1 - r0 + 1) * 4 > cols * rows;
                if everywhere || big || !inside {
                    always.push(i as u32);
                    continue;
                }
                // A footprint one cell wide or high touches every cell of its box (it is
                // connected, so it meets every row of a column), so `covers` is asked only of
                // wider ones.
                let thin = c0 == c1 || r0 == r1;
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        let lo = (
                            origin.0 + c as f32 * cell_m - WIDEN_M,
                            origin.1 + r as f32 * cell_m - WIDEN_M,
                        );
                        let hi = (lo.0 + cell_m + 2.0 * WIDEN_M, lo.1 + cell_m + 2.0 * WIDEN_M);
                        if thin || covers(i, lo, hi) {
                            pairs.push(((r * cols + c) as u32, i as u32));
                        }
                    }
                }
            }
            (pairs, always)
        };
        let chunks: Vec<_> = if footprints.len() > CHUNK {
            footprints
                .par_chunks(CHUNK)
                .enumerate()
                .map(|(k, chunk)| place(k * CHUNK, chunk))
                .collect()
        } else {
            vec![place(0, &footprints)]
        };
        let always: Vec<u32> = chunks.iter().flat_map(|c| c.1.iter().copied()).collect();
        let pairs = chunks.iter().flat_map(|c| c.0.iter());
        let mut starts = vec![0u32; cols * rows + 1];
        for &(cell, _) in pairs.clone() {
            starts[cell as usize + 1] += 1;
        }
        for k in 1..starts.len() {
            starts[k] += starts[k - 1];
        }
        let mut next = starts.clone();
        let mut ids = vec![0u32; starts[cols * rows] as usize];
        for &(cell, i) in pairs {
            ids[next[cell as usize] as usize] = i;
            next[cell as usize] += 1;
        }
        PlanGrid {
            origin,
            cell_m,
            cols,
            rows,
            starts,
            ids,
            always,
        }
    }

    pub fn always(&self) -> &[u32] {
        &self.always
    }

    fn cell(&self, c: usize, r: usize) -> &[u32] {
        let k = r * self.cols + c;
        &self.ids[self.starts[k] as usize..self.starts[k + 1] as usize]
    }

    /// Visits the cells the ray `o + t d` (horizontal part) crosses from `o` outwards, each with
    /// the distance at which the ray enters it, until `visit` returns false or the ray leaves
    /// the plan. Returns false when `o` lies outside the plan (nothing was visited).
    #[inline(always)]
    pub fn walk(
        &self,
        o: (f32, f32),
        d: (f32, f32),
        mut visit: impl FnMut(f32, &[u32]) -> bool,
    ) -> bool {
        let cell_m = self.cell_m;
        let (fx, fy) = (
            (o.0 - self.origin.0) / cell_m,
            (o.1 - self.origin.1) / cell_m,
        );
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.cols as f32 && fy < self.rows as f32) {
            return false;
        }
        let (mut c, mut r) = (fx as isize, fy as isize);
        let axis = |f: f32, cell: isize, d: f32| -> (isize, f32, f32) {
            if d > 0.0 {
                (1, ((cell + 1) as f32 - f) * cell_m / d, cell_m / d)
            } else if d < 0.0 {
                (-1, (cell as f32 - f) * cell_m / d, -cell_m / d)
            } else {
                (0, f32::INFINITY, f32::INFINITY)
            }
        };
        let (step_c, mut next_c, delta_c) = axis(fx, c, d.0);
        let (step_r, mut next_r, delta_r) = axis(fy, r, d.1);
        let mut t_in = 0.0;
        loop {
            if !visit(t_in, self.cell(c as usize, r as usize)) {
                return true;
            }
            if next_c < next_r {
                c += step_c;
                t_in = next_c;
                next_c += delta_c;
            } else {
                r += step_r;
                t_in = next_r;
                next_r += delta_r;
            }
            if c < 0 || r < 0 || c as usize >= self.cols || r as usize >= self.rows {
                return true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Vec3;

    fn block(min: [f32; 3], max: [f32; 3], kind: BlockKind) -> Block {
        Block {
            min: Vec3::from(min),
            max: Vec3::from(max),
            layer: 2,
            kind,
        }
    }

    #[test]
    fn a_walk_meets_the_boxes_along_the_ray_in_order_and_skips_the_others() {
        let blocks = [
            block([0.0, 0.0, -0.2], [20.0, 8.0, 0.0], BlockKind::Floor),
            block([3.0, 1.0, 0.0], [3.5, 1.5, 1.0], BlockKind::Furniture),
            block([6.0, 0.0, 0.0], [7.0, 4.0, 3.0], BlockKind::Wall),
            block([2.0, 3.0, 0.0], [2.5, 3.5, 1.0], BlockKind::Furniture),
        ];
        let grid = PlanGrid::new(&blocks, (20.0, 8.0));
        assert_eq!(grid.always(), &[0]);
        let mut met = vec![];
        let mut last_t = -1.0;
        let inside = grid.walk((0.6, 1.2), (1.0, 0.0), |t, ids| {
            assert!(t >= last_t, "cells out of order");
            last_t = t;
            for &i in ids {
                if !met.contains(&i) {
                    met.push(i);
                }
            }
            true
        });
        assert!(inside);
        assert_eq!(met, vec![1, 2], "the furniture at y 3 is off the ray");
        // Cells are entered every CELL_M of x; a walk stops when told to, here in the first
        // cell the wall's widened edge reaches.
        let mut ts = vec![];
        grid.walk((0.6, 1.2), (1.0, 0.0), |t, ids| {
            ts.push(t);
            !ids.contains(&2)
        });
        let wall_cell = ((6.0 - WIDEN_M) / CELL_M).floor() as usize;
        assert_eq!(ts.len(), wall_cell + 1, "{ts:?}");
        for (k, t) in ts.iter().enumerate().skip(1) {
            assert!((t - (k as f32 * CELL_M - 0.6)).abs() < 1e-5, "{ts:?}");
        }
        assert!(!grid.walk((-1.0, 1.0), (1.0, 0.0), |_, _| true));
    }

    #[test]
    fn a_grid_of_many_items_built_in_chunks_lists_each_where_it_covers_in_item_order() {
        // Past `CHUNK` items the pairs are made on rayon's threads, chunk by chunk: each cell
        // must still list exactly its items, in order, and every item its own index.
        let n = 3 * CHUNK + 17;
        let (size, cell_m) = ((50.0, 30.0), 1.0);
        let foot = |i: usize| {
            let (x, y) = (
                (i * 7919 % 4900) as f32 / 100.0,
                (i * 104_729 % 2900) as f32 / 100.0,
            );
            let w = 0.1 + (i % 5) as f32 * 0.3;
            (
                (x, y),
                (x + w, y + 0.2 + (i % 3) as f32 * 0.4),
                i.is_multiple_of(1000),
            )
        };
        // Odd items cover only the cells their lower left corner is in.
        let covers = |i: usize, lo: (f32, f32), hi: (f32, f32)| {
            let ((x, y), _, _) = foot(i);
            i.is_multiple_of(2) || (lo.0..hi.0).contains(&x) && (lo.1..hi.1).contains(&y)
        };
        let grid = PlanGrid::over((0..n).map(foot), (0.0, 0.0), size, cell_m, covers);
        // Tested for every ray: those marked so and those reaching past the plan's edge.
        let everywhere = |i: usize| {
            let (_, max, marked) = foot(i);
            marked || max.0 > size.0 || max.1 > size.1
        };
        let always: Vec<u32> = (0..n)
            .filter(|&i| everywhere(i))
            .map(|i| i as u32)
            .collect();
        assert!(always.len() > 3 && always.len() < n / 10);
        assert_eq!(grid.always(), &always[..]);
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                let lo = (c as f32 * cell_m - WIDEN_M, r as f32 * cell_m - WIDEN_M);
                let hi = (lo.0 + cell_m + 2.0 * WIDEN_M, lo.1 + cell_m + 2.0 * WIDEN_M);
                let want: Vec<u32> = (0..n)
                    .filter(|&i| {
                        let (min, max, _) = foot(i);
                        let overlaps =
                            min.0 <= hi.0 && max.0 >= lo.0 && min.1 <= hi.1 && max.1 >= lo.1;
                        let (c0, c1) = ((min.0 - WIDEN_M) / cell_m, (max.0 + WIDEN_M) / cell_m);
                        let (r0, r1) = ((min.1 - WIDEN_M) / cell_m, (max.1 + WIDEN_M) / cell_m);
                        let thin = c0.floor() == c1.floor() || r0.floor() == r1.floor();
                        !everywhere(i) && overlaps && (thin || covers(i, lo, hi))
                    })
                    .map(|i| i as u32)
                    .collect();
                assert_eq!(grid.cell(c, r), &want[..], "cell ({c}, {r})");
            }
        }
    }
}
