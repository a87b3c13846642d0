//! Action spaces (SPEC section 4): the perception-based N x N grid over the camera image, its
//! dilated and rotated variants, and the Tello's three moves.

use rand::Rng;

use crate::env::{ActionConfig, ActionKind, ActionVariant};

use crate::render::CameraConfig;

/// What an action asks of the drone, relative to its current heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Heading change in radians, positive = counter-clockwise (a left turn).
    pub yaw_delta: f32,
    pub horizontal_m: f32,
    /// Climb in metres (negative dives).
    pub vertical_m: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ActionSpace {
    /// Action a = i * N + j flies towards cell (row i, column j) of the image: row 0 is the
    /// image's top (climb), column 0 its left (turn left).
    Perception {
        n: u32,
        /// One cell's angle, horizontally and vertically, in degrees.
        cell_h_deg: f32,
        cell_v_deg: f32,
        step_m: f32,
        noise_fraction: f32,
        scale: f32,
        offset_cells: f32,
    },
    /// 0 = forward, 1 = rotate clockwise, 2 = rotate counter-clockwise.
    Tello { forward_m: f32, turn_deg: f32 },
}

impl ActionSpace {
    pub fn from_config(a: &ActionConfig, cam: &CameraConfig) -> Self {
        match a.kind {
            ActionKind::Tello => ActionSpace::Tello {
                forward_m: a.tello_forward_m,
                turn_deg: a.tello_turn_deg,
            },
            ActionKind::Perception => ActionSpace::Perception {
                n: a.grid,
                cell_h_deg: cam.fov_h_deg / a.grid as f32,
                cell_v_deg: cam.fov_v_deg / a.grid as f32,
                step_m: a.step_m,
                noise_fraction: a.noise_fraction,
                scale: if a.variant == ActionVariant::Dilated {
                    a.dilation
                } else {
                    1.0
                },
                offset_cells: if a.variant == ActionVariant::Rotated {
                    a.rotation_cells
                } else {
                    0.0
                },
            },
        }
    }

    pub fn len(&self) -> usize {
        match self {
            ActionSpace::Perception { n, .. } => (n * n) as usize,
            ActionSpace::Tello { .. } => 3,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Noise-free (yaw psi, pitch theta) of a perception action in degrees, as in the SPEC:
    /// psi_j = FOV_h/N (j - (N-1)/2), theta_i = FOV_v/N (i - (N-1)/2), then the variant.
    pub fn nominal_angles(&self, action: usize) -> Option<(f32, f32)> {
        let ActionSpace::Perception {
            n,
            cell_h_deg,
            cell_v_deg,
            scale,
            offset_cells,
            ..
        } = *self
        else {
            return None;
        };
        let (i, j) = ((action as u32 / n) as f32, (action as u32 % n) as f32);
        let mid = (n as f32 - 1.0) / 2.0;
        let psi = cell_h_deg * (j - mid + offset_cells) * scale;
        let theta = cell_v_deg * (i - mid + offset_cells) * scale;
        Some((psi, theta))
    }

    /// The motion of an action, with the perception space's uniform angle noise.
    pub fn motion(&self, action: usize, rng: &mut impl Rng) -> Motion {
        match *self {
            ActionSpace::Perception {
                cell_h_deg,
                cell_v_deg,
                step_m,
                noise_fraction,
                ..
            } => {
                let (psi, theta) = self.nominal_angles(action).expect("perception space");
                let mut noisy = |cell: f32| {
                    let b = cell * noise_fraction;
                    if b > 0.0 {
                        rng.random_range(-b..=b)
                    } else {
                        0.0
                    }
                };
                let psi = (psi + noisy(cell_h_deg)).to_radians();
                let theta = (theta + noisy(cell_v_deg)).to_radians();
                // Image column right of centre turns right (clockwise); rows above centre climb.
                Motion {
                    yaw_delta: -psi,
                    horizontal_m: step_m,
                    vertical_m: -step_m * theta.sin(),
                }
            }
            ActionSpace::Tello {
                forward_m,
                turn_deg,
            } => match action {
                0 => Motion {
                    yaw_delta: 0.0,
                    horizontal_m: forward_m,
                    vertical_m: 0.0,
                },
                1 => Motion {
                    yaw_delta: -turn_deg.to_radians(),
                    horizontal_m: 0.0,
                    vertical_m: 0.0,
                },
                _ => Motion {
                    yaw_delta: turn_deg.to_radians(),
                    horizontal_m: 0.0,
                    vertical_m: 0.0,
                },
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use rand::SeedableRng;

    fn space(variant: &str) -> ActionSpace {
        let c = Config::load("tiny", &[format!("actions.variant={variant}")]).unwrap();
        ActionSpace::from_config(&c.actions, &c.camera)
    }

    #[test]
    fn angles_match_the_spec() {
        let s = space("normal");
        assert_eq!(s.len(), 25);
        let yaws: Vec<f32> = (0..5).map(|j| s.nominal_angles(j).unwrap().0).collect();
        let pitches: Vec<f32> = (0..5).map(|i| s.nominal_angles(i * 5).unwrap().1).collect();
        for (got, want) in yaws.iter().zip([-32.0, -16.0, 0.0, 16.0, 32.0]) {
            assert!((got - want).abs() < 1e-4, "{yaws:?}");
        }
        for (got, want) in pitches.iter().zip([-18.0, -9.0, 0.0, 9.0, 18.0]) {
            assert!((got - want).abs() < 1e-4, "{pitches:?}");
        }
        let d = space("dilated");
        assert!((d.nominal_angles(4).unwrap().0 - 38.4).abs() < 1e-4);
        let r = space("rotated");
        let (psi, theta) = r.nominal_angles(12).unwrap();
        assert!((psi - 4.0).abs() < 1e-4 && (theta - 2.25).abs() < 1e-4);
    }

    #[test]
    fn noise_stays_within_a_sixth_of_a_cell_and_directions_are_right() {
        let s = space("normal");
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..500 {
            let m = s.motion(14, &mut rng); // row 2 (level), column 4 (right)
            let yaw_deg = -m.yaw_delta.to_degrees();
            assert!((yaw_deg - 32.0).abs() <= 16.0 / 6.0 + 1e-4, "{yaw_deg}");
            assert!(m.vertical_m.abs() <= 0.4 * (1.5f32).to_radians().sin() + 1e-6);
        }
        assert!(s.motion(2, &mut rng).vertical_m > 0.0, "row 0 climbs");
        let t = ActionSpace::Tello {
            forward_m: 0.5,
            turn_deg: 45.0,
        };
        assert_eq!(t.len(), 3);
        assert!(t.motion(1, &mut rng).yaw_delta < 0.0, "cw turns right");
    }
}
