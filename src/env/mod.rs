//! The RL environment over the simulator: action spaces, the depth reward, crashes, distance,
//! resets, and K drones stepped together and rendered in one batch.

mod actions;
mod config;
mod depth_grid;
mod reward;
pub mod sensor;
mod sim_env;
mod views;

use anyhow::Result;

pub use actions::{ActionSpace, Motion};
pub use config::{ActionConfig, ActionKind, ActionVariant, EnvConfig, RewardConfig, SensorConfig};
pub use depth_grid::depth_grid;
pub use reward::{centre_depth, depth_reward};
pub use sensor::{resize_rgb, Sensor};
pub use sim_env::{SimEnv, SimEnvBuilder, TooFewStarts};
pub use views::{append_depth_on_grid, depth_on_grid, FinalView};

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crash {
    /// The depth window's C fell below the threshold.
    TooClose,
    /// The drone's collider touched something, left the plan or got stuck.
    Collision(crate::sim::Collision),
}

impl Crash {
    /// The crash kind's name in logs, tags and the Python package's `info["crash"]`.
    pub fn name(self) -> &'static str {
        use crate::sim::Collision;
        match self {
            Crash::TooClose => "too_close",
            Crash::Collision(Collision::Contact) => "contact",
            Crash::Collision(Collision::OutOfBounds) => "out_of_bounds",
            Crash::Collision(Collision::Stuck) => "stuck",
        }
    }
}

/// The result of one step of one drone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub reward: f32,
    /// The episode ended (a crash); the environment has already reset this drone.
    pub done: bool,
    pub crash: Option<Crash>,
    /// Horizontal distance flown in this step.
    pub distance_m: f32,
    /// Safe flight of the episode so far (of the ended episode, when `done`).
    pub episode_m: f32,
}

/// What the learning loop sees of an environment: the simulator, a vectorised simulator and a
/// real drone all implement it. Observations are RGB u8 frames, row-major, 3 bytes per pixel.
pub trait Environment {
    fn num_envs(&self) -> usize;
    fn num_actions(&self) -> usize;
    /// (width, height) of the observation frames.
    fn frame_size(&self) -> (u32, u32);
    /// The current frame of drone `i`.
    fn observation(&self, i: usize) -> &[u8];
    /// Steps every drone with its action; a drone whose episode ends is reset at once.
    fn step(&mut self, actions: &[usize]) -> Result<Vec<Step>>;
    /// Drone `i`'s current view as a `grid` x `grid` map of normalised depth (see
    /// [`depth_grid`]), for the auxiliary depth loss; None where no depth is known (a real drone).
    fn depth_grid(&self, _i: usize, _grid: usize) -> Option<Vec<f32>> {
        None
    }
}
