//! Triangle soups of simple solids, wound counter-clockwise seen from the free side: the
//! geometry of the generated mesh worlds and of the tests' fixtures.

use crate::sim::Vec3;

pub type Soup = Vec<[Vec3; 3]>;

/// A quad `a b c d` (counter-clockwise seen from the side its normal points to) as two triangles.
pub fn quad(out: &mut Soup, a: Vec3, b: Vec3, c: Vec3, d: Vec3) {
    out.push([a, b, c]);
    out.push([a, c, d]);
}

/// Quads `a b c d` counter-clockwise seen from outside a solid, each turned to face in if
/// `inward`.
fn quads(out: &mut Soup, faces: impl IntoIterator<Item = [Vec3; 4]>, inward: bool) {
    for [a, b, c, d] in faces {
        if inward {
            quad(out, d, c, b, a);
        } else {
            quad(out, a, b, c, d);
        }
    }
}

/// A box's faces; `inward`: seen from inside (a room), else from outside (a solid).
pub fn cuboid(out: &mut Soup, min: Vec3, max: Vec3, inward: bool) {
    let p = |x: bool, y: bool, z: bool| {
        Vec3::new(
            if x { max.x } else { min.x },
            if y { max.y } else { min.y },
            if z { max.z } else { min.z },
        )
    };
    let faces = [
        [
            p(true, false, false),
            p(true, true, false),
            p(true, true, true),
            p(true, false, true),
        ],
        [
            p(false, true, false),
            p(false, false, false),
            p(false, false, true),
            p(false, true, true),
        ],
        [
            p(true, true, false),
            p(false, true, false),
            p(false, true, true),
            p(true, true, true),
        ],
        [
            p(false, false, false),
            p(true, false, false),
            p(true, false, true),
            p(false, false, true),
        ],
        [
            p(false, false, true),
            p(true, false, true),
            p(true, true, true),
            p(false, true, true),
        ],
        [
            p(false, true, false),
            p(true, true, false),
            p(true, false, false),
            p(false, false, false),
        ],
    ];
    quads(out, faces, inward);
}

/// A vertical cylinder of `segments` sides from `z0` to `z1`; `inward`: its inside is free
/// (a round room, open at both ends), else a solid pillar with caps.
pub fn cylinder(
    out: &mut Soup,
    centre: (f32, f32),
    r: f32,
    z0: f32,
    z1: f32,
    segments: usize,
    inward: bool,
) {
    let at = |k: usize, z: f32| {
        // The last side ends at the first's corners, bit for bit: the pillar is closed.
        let a = (k % segments) as f32 / segments as f32 * std::f32::consts::TAU;
        Vec3::new(centre.0 + r * a.cos(), centre.1 + r * a.sin(), z)
    };
    for k in 0..segments {
        let (a0, a1, b1, b0) = (at(k, z0), at(k + 1, z0), at(k + 1, z1), at(k, z1));
        if inward {
            quad(out, a1, a0, b0, b1);
        } else {
            quad(out, a0, a1, b1, b0);
            let (c0, c1) = (
                Vec3::new(centre.0, centre.1, z0),
                Vec3::new(centre.0, centre.1, z1),
            );
            out.push([c1, b0, b1]);
            out.push([c0, a1, a0]);
        }
    }
}

/// The arc of a vertical wall of radius `r` from angle `a0` to `a1` (radians), seen from the
/// centre's side if `inward`: curved corridors and atria.
#[allow(clippy::too_many_arguments)]
pub fn arc_wall(
    out: &mut Soup,
    centre: (f32, f32),
    r: f32,
    a0: f32,
    a1: f32,
    z0: f32,
    z1: f32,
    segments: usize,
    inward: bool,
) {
    let at = |k: usize, z: f32| {
        let a = a0 + (a1 - a0) * k as f32 / segments as f32;
        Vec3::new(centre.0 + r * a.cos(), centre.1 + r * a.sin(), z)
    };
    for k in 0..segments {
        let (p0, p1, q1, q0) = (at(k, z0), at(k + 1, z0), at(k + 1, z1), at(k, z1));
        let ccw = (a1 > a0) != inward;
        if ccw {
            quad(out, p0, p1, q1, q0);
        } else {
            quad(out, p1, p0, q0, q1);
        }
    }
}

/// A solid over a convex footprint (`corners` counter-clockwise seen from above) from `z0` to
/// `z1`, seen from outside; a cap is left out where it would lie in the floor or the ceiling,
/// coplanar with another face and never seen.
pub fn prism(out: &mut Soup, corners: &[(f32, f32)], z0: f32, z1: f32, caps: (bool, bool)) {
    let at = |k: usize, z: f32| {
        let (x, y) = corners[k % corners.len()];
        Vec3::new(x, y, z)
    };
    for k in 0..corners.len() {
        quad(out, at(k, z0), at(k + 1, z0), at(k + 1, z1), at(k, z1));
    }
    for k in 1..corners.len().saturating_sub(1) {
        if caps.0 {
            out.push([at(0, z0), at(k + 1, z0), at(k, z0)]);
        }
        if caps.1 {
            out.push([at(0, z1), at(k, z1), at(k + 1, z1)]);
        }
    }
}

/// A regular polygon of `segments` corners around `centre`, counter-clockwise, starting at
/// angle `a0`: the footprint of round things for [`prism`].
pub fn circle(centre: (f32, f32), r: f32, segments: usize, a0: f32) -> Vec<(f32, f32)> {
    (0..segments)
        .map(|k| {
            let a = a0 + k as f32 / segments as f32 * std::f32::consts::TAU;
            (centre.0 + r * a.cos(), centre.1 + r * a.sin())
        })
        .collect()
}

/// A rectangle `length` x `width` centred on `centre`, its length along angle `yaw` (radians):
/// the footprint of a wall or a piece of furniture at any angle.
pub fn rect(centre: (f32, f32), length: f32, width: f32, yaw: f32) -> Vec<(f32, f32)> {
    let (s, c) = yaw.sin_cos();
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|(u, v)| {
            let (dx, dy) = (u * 0.5 * length, v * 0.5 * width);
            (centre.0 + c * dx - s * dy, centre.1 + s * dx + c * dy)
        })
        .collect()
}

/// Six faces between a bottom and a top quad (each counter-clockwise seen from above, corner k
/// of one above corner k of the other), two triangles each: the bottom, the top, then the side
/// from corner k to k + 1 for each k. Leaning walls, wedges and ramps. `inward`: seen from
/// inside (a room), else from outside (a solid).
pub fn hexahedron(out: &mut Soup, bottom: [Vec3; 4], top: [Vec3; 4], inward: bool) {
    let mut faces = vec![
        [bottom[0], bottom[3], bottom[2], bottom[1]],
        [top[0], top[1], top[2], top[3]],
    ];
    for k in 0..4 {
        let n = (k + 1) % 4;
        faces.push([bottom[k], bottom[n], top[n], top[k]]);
    }
    quads(out, faces, inward);
}

/// A flat ring between radii `r0` and `r1` at height `z`, seen from above (`up`) or below: the
/// floor and ceiling of round rooms.
pub fn ring(
    out: &mut Soup,
    centre: (f32, f32),
    r0: f32,
    r1: f32,
    z: f32,
    segments: usize,
    up: bool,
) {
    let at = |r: f32, k: usize| {
        // As the cylinder's: the last quad ends where the first begins, bit for bit.
        let a = (k % segments) as f32 / segments as f32 * std::f32::consts::TAU;
        Vec3::new(centre.0 + r * a.cos(), centre.1 + r * a.sin(), z)
    };
    for k in 0..segments {
        let (a, b, c, d) = (at(r0, k), at(r1, k), at(r1, k + 1), at(r0, k + 1));
        if up {
            quad(out, a, b, c, d);
        } else {
            quad(out, d, c, b, a);
        }
    }
}
