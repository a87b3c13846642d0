//! Mesh worlds written from code: a pillared hall of any triangle count, for the simulator's
//! benchmarks and as a world to fly in. Each is a binary glTF and the env file naming it.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::shapes::{cuboid, cylinder, Soup};
use super::write::{gltf, NamedPart};
use crate::sim::Vec3;

/// A hall `size` (m) x 3 m high with `grid` round pillars of `segments` sides:
/// 12 + 4 * segments * grid.0 * grid.1 triangles.
pub struct Hall {
    pub name: &'static str,
    pub size: (f32, f32),
    pub grid: (usize, usize),
    pub segments: usize,
}

/// The simulator benchmark's halls: 20,172 and 199,692 triangles.
pub const BENCH_HALLS: [Hall; 2] = [
    Hall {
        name: "hall20k",
        size: (30.0, 20.0),
        grid: (15, 7),
        segments: 48,
    },
    Hall {
        name: "hall200k",
        size: (60.0, 40.0),
        grid: (30, 13),
        segments: 128,
    },
];

/// The load benchmark's hall: 998,412 triangles, about the million a large scan holds.
pub const LOAD_HALL: Hall = Hall {
    name: "hall1m",
    size: (120.0, 80.0),
    grid: (60, 26),
    segments: 160,
};

/// Writes `hall` to `dir` as `NAME.glb` and `NAME.toml`; returns the env file.
pub fn pillar_hall(dir: &Path, hall: &Hall) -> Result<PathBuf> {
    let Hall {
        name,
        size: (width, depth),
        grid: (nx, ny),
        segments,
    } = *hall;
    let mut room = Soup::new();
    cuboid(&mut room, Vec3::ZERO, Vec3::new(width, depth, 3.0), true);
    let mut pillars = Soup::new();
    let (dx, dy) = (width / nx as f32, depth / ny as f32);
    for i in 0..nx {
        for j in 0..ny {
            // Every other row shifted by half a bay, so no corridor runs straight through.
            let shift = if j % 2 == 1 { 0.25 * dx } else { -0.25 * dx };
            let c = ((i as f32 + 0.5) * dx + shift, (j as f32 + 0.5) * dy);
            cylinder(&mut pillars, c, 0.2 * dx.min(dy), 0.0, 3.0, segments, false);
        }
    }
    let parts = [
        NamedPart::new("walls", &room, [0.8; 3]),
        NamedPart::new("pillars", &pillars, [0.5; 3]),
    ];
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let glb = dir.join(format!("{name}.glb"));
    std::fs::write(&glb, gltf(&parts, true))
        .with_context(|| format!("cannot write {}", glb.display()))?;
    let env = dir.join(format!("{name}.toml"));
    let text = format!(
        r#"# A generated hall of round pillars ({} triangles): `navrl::sim::mesh::generate`.
name = "{name}"
role = "test"
description = "generated hall, {nx}x{ny} round pillars"
cell_m = 0.5
height_m = 3.0
texture_seed = 17
light = {{ ambient = 0.4, sun = [0.3, 0.2, 1.0], intensity = 0.6, tint = [1.0, 1.0, 1.0] }}

[[mesh]]
file = "{name}.glb"
up = "y"

[[start]]
x = {:?}
y = {:?}
yaw_deg = 0.0
"#,
        room.len() + pillars.len(),
        0.5 * dx,
        dy,
    );
    std::fs::write(&env, text).with_context(|| format!("cannot write {}", env.display()))?;
    Ok(env)
}
