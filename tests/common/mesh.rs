//! Helpers of the mesh-world tests: env files, a camera, views inside a world, drawing.

use std::sync::Arc;

use navrl::config::Config;
use navrl::render::{Camera, Frame, Renderer};
use navrl::sim::{Drone, DronePose, Vec3, World};

pub const LIGHT: &str =
    "light = { ambient = 0.4, sun = [0.3, 0.2, 1.0], intensity = 0.6, tint = [1.0, 1.0, 1.0] }";

/// An env file of a test world: `meshes` and `starts` are its `[[mesh]]` and `[[start]]` tables.
pub fn env_file(name: &str, meshes: &str, starts: &str) -> String {
    format!(
        "name = \"{name}\"\nrole = \"test\"\ncell_m = 0.5\nheight_m = 3.0\ntexture_seed = 5\n{LIGHT}\n{meshes}\n{starts}"
    )
}

pub fn camera(width: u32, height: u32) -> Camera {
    let mut cfg = Config::load("tiny", &[]).unwrap();
    cfg.camera.width = width;
    cfg.camera.height = height;
    Camera::from_config(&cfg.camera)
}

pub fn drone() -> Drone {
    Drone {
        radius: 0.15,
        stuck_m: 0.02,
    }
}

/// 24 level views around `around` at 1.2 m, none inside anything.
pub fn views(world: &World, around: (f32, f32)) -> Vec<DronePose> {
    let mut poses = vec![];
    for k in 0..8 {
        for (dx, dy) in [(0.0, 0.0), (0.7, -0.6), (-0.5, 0.8)] {
            poses.push(DronePose {
                pos: Vec3::new(around.0 + dx, around.1 + dy, 1.2),
                yaw: k as f32 * 0.8 + 0.1,
            });
        }
    }
    assert!(poses.iter().all(|p| !drone().overlaps(world, p.pos)));
    poses
}

/// Share of pixels whose depths agree within 1 % of the second's (1 mm below 0.1 m).
pub fn depth_agreement(a: &Frame, b: &Frame) -> f32 {
    let close = a
        .depth
        .iter()
        .zip(&b.depth)
        .filter(|(x, y)| (*x - *y).abs() <= 0.01 * y.max(0.1))
        .count();
    close as f32 / a.depth.len() as f32
}

pub fn draw(r: &mut dyn Renderer, world: &Arc<World>, poses: &[DronePose]) -> Vec<Frame> {
    let id = r.add_scene(world.clone()).unwrap();
    let mut out = vec![];
    r.render(id, poses, &mut out).unwrap();
    out
}
