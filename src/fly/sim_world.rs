//! The simulator as the emulated Tello's world: moves are swept through the environment's
//! colliders and the camera is the simulator's renderer at the video's size, with the field
//! of view the networks were trained with (so a resized video frame looks like training).

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use parry3d::math::Vec3;

use crate::config::Config;
use crate::render::{make_renderer, Frame, Renderer, SceneId};
use crate::sim::{Drone, DronePose, Library, TextureSet, World};
use crate::tello::fake::{BodyPose, FakeWorld};

pub struct SimWorld {
    world: Arc<World>,
    drone: Drone,
    renderer: Box<dyn Renderer>,
    scene: SceneId,
    start: BodyPose,
    frames: Vec<Frame>,
}

impl SimWorld {
    /// Environment `env` of the library, from its start pose `start`, camera `width` x `height`.
    pub fn new(cfg: &Config, env: &str, start: usize, width: u32, height: u32) -> Result<Self> {
        let lib = Library::from_config(&cfg.library)?;
        let spec = lib.get(env)?;
        let s = spec.starts.get(start).with_context(|| {
            format!(
                "{env} has {} start poses, not {}",
                spec.starts.len(),
                start + 1
            )
        })?;
        let textures = Arc::new(TextureSet::builtin()?);
        let world = Arc::new(World::build(spec, &textures));
        let mut camera = cfg.camera.clone();
        camera.width = width;
        camera.height = height;
        let mut renderer = make_renderer(&camera, textures)?;
        let scene = renderer.add_scene(world.clone())?;
        Ok(SimWorld {
            world,
            drone: Drone {
                radius: cfg.drone.radius_m,
                stuck_m: 0.0,
            },
            renderer,
            scene,
            start: BodyPose {
                x_m: s.x,
                y_m: s.y,
                z_m: s.z.unwrap_or(cfg.drone.altitude_m),
                yaw_deg: s.yaw_deg,
            },
            frames: vec![],
        })
    }
}

fn to_sim(p: BodyPose) -> DronePose {
    DronePose {
        pos: Vec3::new(p.x_m, p.y_m, p.z_m),
        yaw: p.yaw_deg.to_radians(),
    }
}

impl FakeWorld for SimWorld {
    fn start(&mut self) -> BodyPose {
        self.start
    }

    fn fly(&mut self, from: BodyPose, forward_m: f32, left_m: f32, up_m: f32) -> (BodyPose, bool) {
        let to = from.moved(forward_m, left_m, up_m);
        let delta = Vec3::new(to.x_m - from.x_m, to.y_m - from.y_m, to.z_m - from.z_m);
        let out = self
            .drone
            .step(&self.world, to_sim(from), from.yaw_deg.to_radians(), delta);
        let p = out.pose;
        let reached = BodyPose {
            x_m: p.pos.x,
            y_m: p.pos.y,
            z_m: p.pos.z,
            yaw_deg: from.yaw_deg,
        };
        (reached, out.collision.is_some())
    }

    fn render(&mut self, pose: BodyPose, width: u32, height: u32) -> Result<Vec<u8>> {
        let cam = self.renderer.camera();
        if (cam.width, cam.height) != (width, height) {
            bail!(
                "the emulator's camera is {}x{}, not {width}x{height}",
                cam.width,
                cam.height
            );
        }
        // On the ground the camera would sit inside the floor slab: look from just above it.
        let mut p = to_sim(pose);
        p.pos.z = p.pos.z.max(0.3);
        self.renderer.render(self.scene, &[p], &mut self.frames)?;
        Ok(std::mem::take(&mut self.frames[0].rgb))
    }
}
