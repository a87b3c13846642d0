//! The drone: a sphere that moves by swept steps, so it stops at the first contact whatever
//! the step length (no tunnelling).

use parry3d::math::{Pose, Vec3};
use parry3d::query::{cast_shapes, ShapeCastOptions};
use parry3d::shape::Ball;

use super::world::World;

/// Position (z up, metres) and heading (radians, counter-clockwise from +x seen from above).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DronePose {
    pub pos: Vec3,
    pub yaw: f32,
}

impl DronePose {
    pub fn forward(&self) -> Vec3 {
        Vec3::new(self.yaw.cos(), self.yaw.sin(), 0.0)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Collision {
    /// The swept sphere touched a wall, furniture, floor or ceiling.
    Contact,
    /// The drone left the floor plan.
    OutOfBounds,
    /// A translating move covered less than the stuck threshold.
    Stuck,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveOutcome {
    pub pose: DronePose,
    pub collision: Option<Collision>,
    /// Horizontal distance actually covered.
    pub horizontal_m: f32,
}

/// Distance kept from a surface after a contact, so the next sweep does not start inside it.
const SKIN_M: f32 = 0.005;

#[derive(Debug, Clone, Copy)]
pub struct Drone {
    pub radius: f32,
    pub stuck_m: f32,
}

impl Drone {
    /// Turns to `yaw`, then sweeps the sphere along `delta`, stopping at the first contact.
    pub fn step(&self, world: &World, from: DronePose, yaw: f32, delta: Vec3) -> MoveOutcome {
        let ball = Ball::new(self.radius);
        let len = delta.length();
        let mut travelled = delta;
        let mut collision = None;
        if len > 0.0 {
            let toi = world
                .colliders()
                .filter_map(|shape| {
                    let hit = cast_shapes(
                        &Pose::from_translation(from.pos),
                        delta,
                        &ball,
                        &Pose::IDENTITY,
                        Vec3::ZERO,
                        shape,
                        ShapeCastOptions::with_max_time_of_impact(1.0),
                    );
                    // An unsupported shape pair cannot happen (ball vs. cuboids or triangles);
                    // treat it as contact rather than letting the drone through.
                    match hit {
                        Ok(Some(h)) => Some(h.time_of_impact),
                        Ok(None) => None,
                        Err(_) => Some(0.0),
                    }
                })
                .reduce(f32::min);
            if let Some(t) = toi {
                travelled = delta * (t - SKIN_M / len).max(0.0);
                collision = Some(Collision::Contact);
            }
        }
        let pos = from.pos + travelled;
        let (w, h) = world.size;
        let (ox, oy) = world.origin;
        let r = self.radius;
        if collision.is_none()
            && !(pos.x > ox + r
                && pos.y > oy + r
                && pos.x < ox + w - r
                && pos.y < oy + h - r
                && pos.z > r
                && pos.z < world.height_m - r)
        {
            collision = Some(Collision::OutOfBounds);
        }
        if collision.is_none() && len > 0.0 && travelled.length() < self.stuck_m {
            collision = Some(Collision::Stuck);
        }
        MoveOutcome {
            pose: DronePose { pos, yaw },
            collision,
            horizontal_m: (travelled.x * travelled.x + travelled.y * travelled.y).sqrt(),
        }
    }

    /// Whether the sphere at `pos` overlaps anything (used to check start poses).
    pub fn overlaps(&self, world: &World, pos: Vec3) -> bool {
        world.colliders().any(|shape| {
            parry3d::query::intersection_test(
                &Pose::from_translation(pos),
                &Ball::new(self.radius),
                &Pose::IDENTITY,
                shape,
            )
            .map_or(true, |i| i.intersecting)
        })
    }
}
