//! The pinhole camera and the lighting model that both renderers implement.
//!
//! The GPU shader (`shader.wgsl`) computes the same formulas; keep the two in step.

use crate::render::CameraConfig;
use crate::sim::{DronePose, Light, Vec3};

/// Intrinsics of the drone's camera; horizontal and vertical FOV are set separately.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    /// tan(fov_h / 2) and tan(fov_v / 2).
    pub tan_h: f32,
    pub tan_v: f32,
    pub near: f32,
    pub far: f32,
}

impl Camera {
    pub fn from_config(c: &CameraConfig) -> Self {
        Camera {
            width: c.width,
            height: c.height,
            tan_h: (c.fov_h_deg.to_radians() / 2.0).tan(),
            tan_v: (c.fov_v_deg.to_radians() / 2.0).tan(),
            near: c.near_m,
            far: c.far_m,
        }
    }

    /// The z-buffer mapping z = a + b / d of planar depth d: 0 at the near plane, 1 at far.
    pub fn depth_coeffs(&self) -> (f32, f32) {
        let (n, f) = (self.near, self.far);
        (f / (f - n), -n * f / (f - n))
    }

    pub fn pixels(&self) -> usize {
        (self.width * self.height) as usize
    }

    /// Per image row, top first: the ray's vertical component (its forward one is 1).
    pub fn row_slopes(&self) -> Vec<f32> {
        let h = self.height as usize;
        (0..h)
            .map(|py| (1.0 - 2.0 * (py as f32 + 0.5) / h as f32) * self.tan_v)
            .collect()
    }
}

/// Orthonormal camera frame at a drone pose: level camera looking along the heading.
#[derive(Debug, Clone, Copy)]
pub struct Basis {
    pub origin: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
}

impl Basis {
    pub fn at(pose: &DronePose) -> Self {
        let (s, c) = pose.yaw.sin_cos();
        Basis {
            origin: pose.pos,
            forward: Vec3::new(c, s, 0.0),
            right: Vec3::new(s, -c, 0.0),
            up: Vec3::Z,
        }
    }
}

/// The six outward normals of a box's faces: +x, -x, +y, -y, +z, -z (axis * 2, + 1 if negative).
pub const AXIS_NORMALS: [Vec3; 6] = [
    Vec3::X,
    Vec3::NEG_X,
    Vec3::Y,
    Vec3::NEG_Y,
    Vec3::Z,
    Vec3::NEG_Z,
];

/// Lambert shading with an ambient term, the light tinted; both renderers use it.
#[inline]
pub fn shade(albedo: [u8; 4], tint: [f32; 3], normal: Vec3, light: &Light) -> [u8; 3] {
    let lit = brightness(normal, light);
    let ch = |k: usize| {
        ((albedo[k] as f32 / 255.0 * tint[k] * light.tint[k] * lit).clamp(0.0, 1.0) * 255.0).round()
            as u8
    };
    [ch(0), ch(1), ch(2)]
}

/// The ambient and Lambert terms of a face with `normal`: what its albedo is multiplied by.
#[inline]
pub fn brightness(normal: Vec3, light: &Light) -> f32 {
    lit_towards(normal, Vec3::from(light.sun).normalize_or_zero(), light)
}

/// [`brightness`] with the sun's direction already made unit: per pixel, not per face.
#[inline]
pub fn lit_towards(normal: Vec3, sun: Vec3, light: &Light) -> f32 {
    light.ambient + light.intensity * normal.dot(sun).max(0.0)
}

/// World-space texture coordinates of a point on a face: the plane across the normal's
/// largest component (a box face's own plane; a slanted triangle's nearest axis plane).
#[inline]
pub fn face_uv(p: Vec3, normal: Vec3) -> (f32, f32) {
    let a = normal.abs();
    if a.x >= a.y && a.x >= a.z {
        (p.y, p.z)
    } else if a.y >= a.z {
        (p.x, p.z)
    } else {
        (p.x, p.y)
    }
}
