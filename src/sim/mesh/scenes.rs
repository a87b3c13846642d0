//! The built-in mesh worlds, generated from code rather than shipped as files: a round atrium
//! with a curved corridor, a hall with leaning walls, round pillars, ramps and walls at an
//! angle, and an apartment furnished with sofas, tables, chairs and lamps. Each is one binary
//! glTF (+y up, parts named for `part_textures`), read through the same loader as a user's
//! file; `examples/mesh_worlds` writes them out for a viewer.

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use super::shapes::{arc_wall, circle, cuboid, hexahedron, prism, quad, rect, ring, Soup};
use super::write::{gltf, NamedPart};
use crate::sim::Vec3;

/// The generated files the built-in environment files name, by file name.
pub const FILES: [&str; 3] = ["atrium.glb", "ramp_hall.glb", "apartment.glb"];

/// The bytes of the built-in mesh file `name`, if it is one.
pub fn file(name: &str) -> Option<Vec<u8>> {
    let parts = match name {
        "atrium.glb" => atrium(),
        "ramp_hall.glb" => ramp_hall(),
        "apartment.glb" => apartment(),
        _ => return None,
    };
    let named: Vec<NamedPart> = parts
        .iter()
        .map(|p| NamedPart::new(p.name, &p.soup, p.colour))
        .collect();
    Some(gltf(&named, true))
}

/// A part being built: its name (a material in the file), colour and triangles.
struct Piece {
    name: &'static str,
    colour: [f32; 3],
    soup: Soup,
}

fn piece(name: &'static str, colour: [f32; 3]) -> Piece {
    Piece {
        name,
        colour,
        soup: Soup::new(),
    }
}

/// The height of every ceiling here that a [`block`] can reach: the apartment's.
const CEILING: f32 = 2.7;

/// A box seen from outside, without the faces that would lie in the floor or the ceiling.
fn block(out: &mut Soup, centre: (f32, f32), size: (f32, f32), z: (f32, f32), yaw: f32) {
    let caps = (z.0 > 0.0, z.1 < CEILING);
    prism(out, &rect(centre, size.0, size.1, yaw), z.0, z.1, caps);
}

/// A round atrium 17 m across and 3 m high around a solid core, ringed by six pillars and
/// split by a curved wall into an inner ring and an outer corridor that meet through a gap.
fn atrium() -> Vec<Piece> {
    let (c, h) = ((0.0, 0.0), 3.0);
    let (core, inner, outer) = (2.5, 5.5, 8.5);
    let mut walls = piece("walls", [0.95, 0.93, 0.9]);
    let mut floor = piece("floor", [0.9, 0.85, 0.8]);
    let mut ceiling = piece("ceiling", [1.0, 1.0, 1.0]);
    let mut curve = piece("curved_wall", [0.85, 0.9, 1.0]);
    let mut pillars = piece("pillars", [0.8, 0.75, 0.7]);
    // The outer wall seen from inside, the core's from outside; neither needs caps.
    arc_wall(&mut walls.soup, c, outer, 0.0, TAU, 0.0, h, 96, true);
    arc_wall(&mut walls.soup, c, core, 0.0, TAU, 0.0, h, 40, false);
    ring(&mut floor.soup, c, core, outer, 0.0, 96, true);
    ring(&mut ceiling.soup, c, core, outer, h, 96, false);
    // The curved wall, 0.3 m thick, open over 60 degrees around +x.
    let (a0, a1, t) = (PI / 6.0, TAU - PI / 6.0, 0.3);
    arc_wall(&mut curve.soup, c, inner, a0, a1, 0.0, h, 60, true);
    arc_wall(&mut curve.soup, c, inner + t, a0, a1, 0.0, h, 60, false);
    for a in [a0, a1] {
        let (s, co) = a.sin_cos();
        let p = |r: f32, z: f32| Vec3::new(r * co, r * s, z);
        let end = [
            p(inner, 0.0),
            p(inner + t, 0.0),
            p(inner + t, h),
            p(inner, h),
        ];
        // The end faces away from the wall, towards the gap.
        let [e0, e1, e2, e3] = end;
        let tangent = Vec3::new(-s, co, 0.0) * if a == a0 { -1.0 } else { 1.0 };
        let n = (e1 - e0).cross(e2 - e0);
        if n.dot(tangent) > 0.0 {
            quad(&mut curve.soup, e0, e1, e2, e3);
        } else {
            quad(&mut curve.soup, e3, e2, e1, e0);
        }
    }
    for k in 0..6 {
        let a = FRAC_PI_2 + k as f32 * TAU / 6.0;
        let at = (4.0 * a.cos(), 4.0 * a.sin());
        arc_wall(&mut pillars.soup, at, 0.35, 0.0, TAU, 0.0, h, 24, false);
    }
    vec![walls, floor, ceiling, curve, pillars]
}

/// A hall 24 x 14 m whose long walls lean in by 0.8 m under a 3.2 m ceiling, with a row of
/// round pillars, two ramps rising from the floor and two walls at 30 degrees to the others.
fn ramp_hall() -> Vec<Piece> {
    let (w, d, h, lean) = (24.0, 14.0, 3.2, 0.8);
    let v = Vec3::new;
    let mut room = Soup::new();
    hexahedron(
        &mut room,
        [
            v(0.0, 0.0, 0.0),
            v(w, 0.0, 0.0),
            v(w, d, 0.0),
            v(0.0, d, 0.0),
        ],
        [
            v(0.0, lean, h),
            v(w, lean, h),
            v(w, d - lean, h),
            v(0.0, d - lean, h),
        ],
        true,
    );
    // hexahedron's faces: the bottom, the top, then the sides.
    let floor = Piece {
        soup: room.drain(..2).collect(),
        ..piece("floor", [0.9, 0.9, 0.9])
    };
    let ceiling = Piece {
        soup: room.drain(..2).collect(),
        ..piece("ceiling", [1.0, 1.0, 1.0])
    };
    let walls = Piece {
        soup: room,
        ..piece("walls", [0.9, 0.9, 0.9])
    };
    let mut pillars = piece("pillars", [0.7, 0.7, 0.75]);
    for k in 0..5 {
        let at = (4.0 + 4.0 * k as f32, 7.0);
        arc_wall(&mut pillars.soup, at, 0.45, 0.0, TAU, 0.0, h, 32, false);
    }
    // Wedges rising from 2 cm to 1.6 m: one along +x, one along -x on the other side.
    let mut ramps = piece("ramps", [0.75, 0.6, 0.45]);
    for (x0, x1, y0, y1, rising) in [(3.0, 9.0, 1.5, 4.0, true), (14.0, 20.0, 10.0, 12.5, false)] {
        let (zl, zr) = if rising { (0.02, 1.6) } else { (1.6, 0.02) };
        hexahedron(
            &mut ramps.soup,
            [
                v(x0, y0, 0.0),
                v(x1, y0, 0.0),
                v(x1, y1, 0.0),
                v(x0, y1, 0.0),
            ],
            [v(x0, y0, zl), v(x1, y0, zr), v(x1, y1, zr), v(x0, y1, zl)],
            false,
        );
    }
    let mut angled = piece("angled_walls", [0.95, 0.85, 0.8]);
    block(
        &mut angled.soup,
        (12.0, 3.5),
        (4.0, 0.25),
        (0.0, 2.4),
        PI / 6.0,
    );
    block(
        &mut angled.soup,
        (9.0, 10.5),
        (4.0, 0.25),
        (0.0, 2.4),
        -PI / 6.0,
    );
    vec![floor, ceiling, walls, pillars, ramps, angled]
}

/// An apartment 12 x 9 m and 2.7 m high: a living room with a sofa, a round coffee table, a
/// dining table with chairs and a floor lamp; a bedroom with a bed, a wardrobe and a lamp; a
/// kitchen with counters, an island and round stools; doorways between them.
fn apartment() -> Vec<Piece> {
    let h = CEILING;
    let mut shell = Soup::new();
    cuboid(&mut shell, Vec3::ZERO, Vec3::new(12.0, 9.0, h), true);
    // cuboid's faces: +x, -x, +y, -y, the top, the bottom.
    let floor = Piece {
        soup: shell.split_off(10),
        ..piece("floor", [0.9, 0.85, 0.8])
    };
    let ceiling = Piece {
        soup: shell.split_off(8),
        ..piece("ceiling", [1.0, 1.0, 1.0])
    };
    let shell = Piece {
        soup: shell,
        ..piece("shell", [0.95, 0.95, 0.92])
    };
    let mut walls = piece("inner_walls", [0.9, 0.88, 0.85]);
    // x = 7 from the living room to the rest, doors at y 2.0-3.2 and 6.0-7.2.
    for (y0, y1) in [(0.0, 2.0), (3.2, 6.0), (7.2, 9.0)] {
        block(
            &mut walls.soup,
            (7.0, (y0 + y1) / 2.0),
            (0.12, y1 - y0),
            (0.0, h),
            0.0,
        );
    }
    for (y0, y1) in [(2.0, 3.2), (6.0, 7.2)] {
        block(
            &mut walls.soup,
            (7.0, (y0 + y1) / 2.0),
            (0.12, y1 - y0),
            (2.1, h),
            0.0,
        );
    }
    // y = 4.5 from the kitchen (south) to the bedroom (north), a door at x 9.0-10.2.
    let (xa, xb) = (7.06, 12.0);
    for (x0, x1) in [(xa, 9.0), (10.2, xb)] {
        block(
            &mut walls.soup,
            ((x0 + x1) / 2.0, 4.5),
            (x1 - x0, 0.12),
            (0.0, h),
            0.0,
        );
    }
    block(&mut walls.soup, (9.6, 4.5), (1.2, 0.12), (2.1, h), 0.0);

    let mut sofa = piece("sofa", [0.55, 0.35, 0.3]);
    let s = &mut sofa.soup;
    block(s, (2.2, 7.9), (2.4, 0.9), (0.0, 0.45), 0.0);
    block(s, (2.2, 8.45), (2.4, 0.2), (0.0, 0.9), 0.0);
    for x in [0.9, 3.5] {
        block(s, (x, 7.9), (0.2, 0.9), (0.45, 0.65), 0.0);
    }
    let mut wood = piece("tables", [0.7, 0.5, 0.3]);
    let t = &mut wood.soup;
    // A round coffee table on a pedestal.
    prism(
        t,
        &circle((2.2, 6.2), 0.55, 28, 0.0),
        0.40,
        0.45,
        (true, true),
    );
    prism(
        t,
        &circle((2.2, 6.2), 0.08, 10, 0.0),
        0.0,
        0.40,
        (false, false),
    );
    // A dining table on four legs, and its chairs.
    let (dx, dy) = (3.5, 2.2);
    block(t, (dx, dy), (1.6, 0.9), (0.72, 0.76), 0.0);
    for (lx, ly) in [(-0.72, -0.37), (0.72, -0.37), (0.72, 0.37), (-0.72, 0.37)] {
        block(t, (dx + lx, dy + ly), (0.06, 0.06), (0.0, 0.72), 0.0);
    }
    let mut chairs = piece("chairs", [0.45, 0.3, 0.2]);
    for (cx, cy, yaw) in [
        (dx - 0.4, dy - 0.75, 0.0),
        (dx + 0.4, dy - 0.75, 0.0),
        (dx - 0.4, dy + 0.75, PI),
        (dx + 0.4, dy + 0.75, PI),
    ] {
        chair(&mut chairs.soup, (cx, cy), yaw);
    }
    let mut lamps = piece("lamps", [1.0, 0.95, 0.75]);
    for (x, y) in [(0.6, 5.2), (11.3, 8.4)] {
        prism(
            &mut lamps.soup,
            &circle((x, y), 0.03, 8, 0.0),
            0.0,
            1.3,
            (false, false),
        );
        prism(
            &mut lamps.soup,
            &circle((x, y), 0.22, 20, 0.0),
            1.3,
            1.6,
            (true, true),
        );
    }
    let mut bedroom = piece("bedroom", [0.6, 0.65, 0.8]);
    let b = &mut bedroom.soup;
    block(b, (9.9, 7.8), (1.6, 2.1), (0.0, 0.5), 0.0);
    block(b, (9.9, 8.9), (1.6, 0.1), (0.0, 1.1), 0.0);
    block(b, (8.0, 8.7), (1.6, 0.6), (0.0, 2.0), 0.0);
    block(b, (11.5, 5.3), (0.45, 0.45), (0.0, 0.55), 0.0);
    let mut kitchen = piece("kitchen", [0.85, 0.85, 0.8]);
    let k = &mut kitchen.soup;
    block(k, (9.7, 0.3), (3.4, 0.6), (0.0, 0.9), 0.0);
    block(k, (11.7, 1.7), (0.6, 3.4), (0.0, 0.9), 0.0);
    block(k, (7.5, 0.35), (0.8, 0.7), (0.0, 1.9), 0.0);
    block(k, (9.6, 2.3), (1.8, 0.8), (0.0, 0.9), 0.0);
    for x in [9.0, 10.2] {
        prism(
            k,
            &circle((x, 3.15), 0.2, 16, 0.0),
            0.55,
            0.62,
            (true, true),
        );
        prism(
            k,
            &circle((x, 3.15), 0.03, 8, 0.0),
            0.0,
            0.55,
            (false, false),
        );
    }
    vec![
        floor, ceiling, shell, walls, sofa, wood, chairs, lamps, bedroom, kitchen,
    ]
}

/// A chair facing `yaw` (its back behind it): seat, back and four legs.
fn chair(out: &mut Soup, at: (f32, f32), yaw: f32) {
    let (s, c) = yaw.sin_cos();
    let turn = |dx: f32, dy: f32| (at.0 + c * dx - s * dy, at.1 + s * dx + c * dy);
    block(out, at, (0.45, 0.45), (0.42, 0.46), yaw);
    block(out, turn(0.0, -0.2), (0.45, 0.05), (0.46, 0.95), yaw);
    for (lx, ly) in [(-0.19, -0.19), (0.19, -0.19), (0.19, 0.19), (-0.19, 0.19)] {
        block(out, turn(lx, ly), (0.04, 0.04), (0.0, 0.42), yaw);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::mesh::{load_bytes, Format, MeshEntry};
    use std::path::{Path, PathBuf};

    #[test]
    fn every_built_in_file_loads_without_dropping_triangles() {
        for name in FILES {
            let bytes = file(name).unwrap();
            let entry: MeshEntry = toml::from_str(&format!("file = {name:?}")).unwrap();
            let mut budget = usize::MAX;
            let m = load_bytes(
                &entry,
                Path::new("."),
                PathBuf::from(name),
                &bytes,
                &mut budget,
            )
            .unwrap();
            assert_eq!(m.dropped, 0, "{name}");
            assert!(m.triangles.len() > 300, "{name}: {}", m.triangles.len());
            assert_eq!(Format::of(Path::new(name)).unwrap(), Format::Gltf);
        }
        assert!(file("nothing.glb").is_none());
    }
}
