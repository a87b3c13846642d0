//! Where the emulated Tello flies: a [`FakeWorld`] answers "where does this move end, and did
//! it hit something" and "what does the camera see". The simulator provides one (in `fly`);
//! [`FlatWorld`], an endless floor under an open sky, serves when no simulator is wanted.

use anyhow::Result;

/// The emulated drone's pose: metres, z above the floor, yaw counter-clockwise from +x in
/// degrees (the Tello's own yaw, clockwise-positive, is its negation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyPose {
    pub x_m: f32,
    pub y_m: f32,
    pub z_m: f32,
    pub yaw_deg: f32,
}

impl BodyPose {
    /// The pose moved by body-frame offsets (forward along the heading, left, up).
    pub fn moved(self, forward_m: f32, left_m: f32, up_m: f32) -> BodyPose {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        BodyPose {
            x_m: self.x_m + forward_m * c - left_m * s,
            y_m: self.y_m + forward_m * s + left_m * c,
            z_m: self.z_m + up_m,
            yaw_deg: self.yaw_deg,
        }
    }
}

impl BodyPose {
    /// `to` relative to this pose, in its body frame: (forward, left, up), metres.
    pub fn body_offset(self, to: BodyPose) -> [f32; 3] {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        let (dx, dy) = (to.x_m - self.x_m, to.y_m - self.y_m);
        [dx * c + dy * s, -dx * s + dy * c, to.z_m - self.z_m]
    }
}

/// The emulator's world; owned by the emulator's threads, hence `Send`.
pub trait FakeWorld: Send {
    /// Where the drone stands before takeoff.
    fn start(&mut self) -> BodyPose;
    /// Flies from `from` by body-frame offsets; returns the pose reached (the first contact,
    /// for a move that hits something) and whether it hit something.
    fn fly(&mut self, from: BodyPose, forward_m: f32, left_m: f32, up_m: f32) -> (BodyPose, bool);
    /// The camera image from `pose`, RGB, `width` x `height`.
    fn render(&mut self, pose: BodyPose, width: u32, height: u32) -> Result<Vec<u8>>;
}

/// An endless checkered floor under a sky gradient: nothing to hit but the floor itself.
#[derive(Debug, Clone, Copy, Default)]
pub struct FlatWorld;

impl FakeWorld for FlatWorld {
    fn start(&mut self) -> BodyPose {
        BodyPose::default()
    }

    fn fly(&mut self, from: BodyPose, forward_m: f32, left_m: f32, up_m: f32) -> (BodyPose, bool) {
        let mut to = from.moved(forward_m, left_m, up_m);
        let hit = to.z_m < 0.1;
        to.z_m = to.z_m.max(0.1);
        (to, hit)
    }

    fn render(&mut self, pose: BodyPose, width: u32, height: u32) -> Result<Vec<u8>> {
        // The Tello's camera: about 80 x 60 degrees at 4:3.
        let (tx, ty) = (40f32.to_radians().tan(), 30f32.to_radians().tan());
        let (s, c) = pose.yaw_deg.to_radians().sin_cos();
        let eye = pose.z_m.max(0.1);
        let mut rgb = Vec::with_capacity((width * height * 3) as usize);
        for row in 0..height {
            let v = (1.0 - 2.0 * (row as f32 + 0.5) / height as f32) * ty;
            for col in 0..width {
                let u = (2.0 * (col as f32 + 0.5) / width as f32 - 1.0) * tx;
                if v >= -1e-3 {
                    let t = (v / ty).clamp(0.0, 1.0);
                    rgb.extend_from_slice(&[
                        (170.0 - 60.0 * t) as u8,
                        (200.0 - 40.0 * t) as u8,
                        235,
                    ]);
                    continue;
                }
                // The ray (1, -u, v) in the body frame meets the floor at distance eye / -v.
                let d = eye / -v;
                let (fx, fy) = (d, -u * d);
                let x = pose.x_m + fx * c - fy * s;
                let y = pose.y_m + fx * s + fy * c;
                let dark = ((x.floor() as i64 + y.floor() as i64) & 1) == 0;
                let fade = (1.0 / (1.0 + 0.05 * d)).clamp(0.3, 1.0);
                let base = if dark { 90.0 } else { 200.0 };
                let g = (base * fade) as u8;
                rgb.extend_from_slice(&[g, g, (g as f32 * 0.9) as u8]);
            }
        }
        Ok(rgb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_follow_the_heading_and_the_floor_stops_a_descent() {
        let p = BodyPose {
            yaw_deg: 90.0,
            z_m: 1.0,
            ..Default::default()
        };
        let q = p.moved(2.0, 1.0, 0.0);
        assert!(
            (q.x_m + 1.0).abs() < 1e-5 && (q.y_m - 2.0).abs() < 1e-5,
            "{q:?}"
        );
        let [f, l, u] = p.body_offset(q);
        assert!((f - 2.0).abs() < 1e-5 && (l - 1.0).abs() < 1e-5 && u.abs() < 1e-6);
        let (r, hit) = FlatWorld.fly(p, 0.0, 0.0, -2.0);
        assert!(hit && r.z_m > 0.0);
        let img = FlatWorld.render(p, 32, 24).unwrap();
        assert_eq!(img.len(), 32 * 24 * 3);
        assert_ne!(img[..3], img[img.len() - 3..], "sky above, floor below");
    }
}
