//! A bounding volume hierarchy over triangles, for the CPU mesh renderer: nodes in one array,
//! split at the median centroid of the widest axis, and a ray's nearest hit found by walking
//! the near child first and skipping boxes beyond the best hit so far.

use crate::sim::Vec3;

/// Triangles per leaf at most.
const LEAF: usize = 4;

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

#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// A leaf's first triangle, or an inner node's second child (its first follows it).
    index: u32,
    /// Triangles of a leaf; 0 for an inner node.
    count: u32,
}

pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangles in leaf order, and each one's index in the caller's list.
    tris: Vec<Prepared>,
    ids: Vec<u32>,
}

impl Bvh {
    pub fn build(triangles: &[[Vec3; 3]]) -> Bvh {
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let centre: Vec<Vec3> = triangles
            .iter()
            .map(|t| (t[0] + t[1] + t[2]) / 3.0)
            .collect();
        let mut nodes = Vec::with_capacity(2 * triangles.len() / LEAF + 1);
        build_node(triangles, &centre, &mut order, 0, &mut nodes);
        Bvh {
            nodes,
            tris: order
                .iter()
                .map(|&i| Prepared::new(&triangles[i as usize]))
                .collect(),
            ids: order,
        }
    }

    /// The nearest triangle the ray meets within [near, far): (distance, its index).
    pub fn nearest(&self, o: Vec3, d: Vec3, near: f32, far: f32) -> Option<(f32, u32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = Vec3::ONE / d;
        let mut best: Option<(f32, u32)> = None;
        let mut best_t = far;
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if slab(node, o, inv, near, best_t).is_none() {
                continue;
            }
            if node.count > 0 {
                let first = node.index as usize;
                for k in first..first + node.count as usize {
                    if let Some(t) = self.tris[k].hit(o, d, near, best_t) {
                        best_t = t;
                        best = Some((t, self.ids[k]));
                    }
                }
                continue;
            }
            let (a, b) = (stack[top] + 1, node.index);
            let ta = slab(&self.nodes[a as usize], o, inv, near, best_t);
            let tb = slab(&self.nodes[b as usize], o, inv, near, best_t);
            // Push the farther child first so the nearer is walked first.
            match (ta, tb) {
                (Some(x), Some(y)) => {
                    let (first, second) = if x <= y { (a, b) } else { (b, a) };
                    stack[top] = second;
                    stack[top + 1] = first;
                    top += 2;
                }
                (Some(_), None) => {
                    stack[top] = a;
                    top += 1;
                }
                (None, Some(_)) => {
                    stack[top] = b;
                    top += 1;
                }
                (None, None) => {}
            }
        }
        best
    }
}

/// Where the ray enters the node's box, if it does before `far`.
#[inline]
fn slab(n: &Node, o: Vec3, inv: Vec3, near: f32, far: f32) -> Option<f32> {
    let t0 = (n.min - o) * inv;
    let t1 = (n.max - o) * inv;
    let enter = t0.min(t1).max_element().max(near);
    let exit = t0.max(t1).min_element().min(far);
    (enter <= exit).then_some(enter)
}

/// Builds the node over `order[..]` (triangle indices), appending it and its subtree to `nodes`;
/// `offset` is where `order` starts in the whole list. Returns the node's index.
fn build_node(
    tris: &[[Vec3; 3]],
    centre: &[Vec3],
    order: &mut [u32],
    offset: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let (mut cmin, mut cmax) = (min, max);
    for &i in order.iter() {
        for v in &tris[i as usize] {
            min = min.min(*v);
            max = max.max(*v);
        }
        cmin = cmin.min(centre[i as usize]);
        cmax = cmax.max(centre[i as usize]);
    }
    let me = nodes.len() as u32;
    nodes.push(Node {
        min,
        max,
        index: offset as u32,
        count: order.len() as u32,
    });
    let span = cmax - cmin;
    if order.len() <= LEAF || span.max_element() <= 0.0 {
        return me;
    }
    let axis = if span.x >= span.y && span.x >= span.z {
        0
    } else if span.y >= span.z {
        1
    } else {
        2
    };
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| {
        centre[a as usize][axis].total_cmp(&centre[b as usize][axis])
    });
    let (left, right) = order.split_at_mut(mid);
    build_node(tris, centre, left, offset, nodes);
    let second = build_node(tris, centre, right, offset + mid, nodes);
    nodes[me as usize].index = second;
    nodes[me as usize].count = 0;
    me
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_nearest_hit_is_the_brute_force_one() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut p = || Vec3::new(rng.random(), rng.random(), rng.random()) * 10.0;
        let tris: Vec<[Vec3; 3]> = (0..500).map(|_| [p(), p(), p()]).collect();
        let bvh = Bvh::build(&tris);
        for _ in 0..500 {
            let (o, d) = (p() - Vec3::splat(5.0), p() - Vec3::splat(5.0));
            let brute = tris
                .iter()
                .enumerate()
                .filter_map(|(i, t)| Prepared::new(t).hit(o, d, 0.0, 1e9).map(|h| (h, i as u32)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            assert_eq!(bvh.nearest(o, d, 0.0, 1e9), brute);
        }
    }
}
