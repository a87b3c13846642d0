//! Which triangles lie on closed surfaces: those whose every edge is met by as many triangles
//! running it one way as the other, all through the surface they are joined into (a box's
//! twelve, a capped pillar's, a room wound inwards). From where the drone can be (outside every
//! solid such surfaces bound), the first surface a ray meets faces it, so a closed triangle seen
//! from behind never shows and the column walk skips it: a wall's back, top and bottom cost
//! nothing. A surface with a hole, or edges met one way only, keeps every triangle.

use rayon::slice::ParallelSliceMut;

use crate::sim::{Tri, Vec3};

/// Per triangle: whether it lies on a closed surface.
pub fn on_closed_surfaces(tris: &[Tri]) -> Vec<bool> {
    let n = tris.len();
    // Corner ids: one per distinct position (-0 and 0 alike). Each corner is one u128, its
    // position's bits above its index, so the sorts compare integers (half the time of tuples).
    let key = |p: Vec3| {
        let [x, y, z] = (p + Vec3::ZERO).to_array().map(f32::to_bits);
        (u128::from(x) << 96) | (u128::from(y) << 64) | (u128::from(z) << 32)
    };
    let mut corners: Vec<u128> = (0..3 * n)
        .map(|k| key(tris[k / 3].v[k % 3]) | k as u128)
        .collect();
    corners.par_sort_unstable();
    let mut id = vec![0u32; 3 * n];
    let mut next = 0u32;
    for (w, &c) in corners.iter().enumerate() {
        if w > 0 && c >> 32 != corners[w - 1] >> 32 {
            next += 1;
        }
        id[c as u32 as usize] = next;
    }
    drop(corners);
    // Each edge as its two corners' ids, lower first, above whether it runs that way and its
    // triangle.
    let mut edges: Vec<u128> = Vec::with_capacity(3 * n);
    for t in 0..n {
        for k in 0..3 {
            let (a, b) = (id[3 * t + k], id[3 * t + (k + 1) % 3]);
            let key = (u128::from(a.min(b)) << 96) | (u128::from(a.max(b)) << 64);
            edges.push(key | (u128::from(a < b) << 32) | t as u128);
        }
    }
    drop(id);
    edges.par_sort_unstable();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let mut open = vec![false; n];
    let triangle = |e: u128| e as u32;
    for group in edges.chunk_by(|a, b| a >> 64 == b >> 64) {
        let forward = group.iter().filter(|&&e| e >> 32 & 1 == 1).count();
        for &e in &group[1..] {
            union(&mut parent, triangle(group[0]), triangle(e));
        }
        if 2 * forward != group.len() {
            open[triangle(group[0]) as usize] = true;
        }
    }
    let mut root_open = vec![false; n];
    for t in 0..n as u32 {
        if open[t as usize] {
            let r = find(&mut parent, t);
            root_open[r as usize] = true;
        }
    }
    (0..n as u32)
        .map(|t| !root_open[find(&mut parent, t) as usize])
        .collect()
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let up = parent[parent[x as usize] as usize];
        parent[x as usize] = up;
        x = up;
    }
    x
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::box_triangles;
    use crate::sim::{Block, BlockKind};

    fn boxed(min: [f32; 3], max: [f32; 3]) -> Vec<Tri> {
        let mut out = vec![];
        let b = Block {
            min: Vec3::from(min),
            max: Vec3::from(max),
            layer: 0,
            kind: BlockKind::Wall,
        };
        box_triangles(&b, &mut out);
        out
    }

    #[test]
    fn a_box_is_closed_and_stays_so_beside_another_but_not_with_a_face_gone() {
        let mut two = boxed([0.0; 3], [1.0, 1.0, 3.0]);
        // Touching along a whole face: edges met twice each way.
        two.extend(boxed([1.0, 0.0, 0.0], [2.0, 1.0, 3.0]));
        assert!(on_closed_surfaces(&two).iter().all(|&c| c));
        let mut open = boxed([5.0; 3], [6.0; 3]);
        open.truncate(10);
        // Away from the boxes: one on a box's edge opens the box's surface too (below).
        let up = Vec3::Z * 9.0;
        let lone = Tri::new([up, Vec3::X + up, Vec3::Y + up], Vec3::Z, 0, [1.0; 3]);
        let all: Vec<Tri> = two.iter().copied().chain(open).chain([lone]).collect();
        let closed = on_closed_surfaces(&all);
        assert!(closed[..24].iter().all(|&c| c), "the two boxes");
        assert!(
            closed[24..].iter().all(|&c| !c),
            "the box without its bottom, the lone triangle"
        );
        two.push(Tri::new(
            [Vec3::ZERO, Vec3::X, Vec3::Y],
            Vec3::Z,
            0,
            [1.0; 3],
        ));
        assert!(
            on_closed_surfaces(&two).iter().all(|&c| !c),
            "a triangle on a box's edge leaves that edge met one way more"
        );
    }
}
