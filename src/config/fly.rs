//! The `[fly]` section: the Tello driver's addresses and timeouts, and the flight's rules.

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};

/// Flying a policy on a DJI Tello (`navrl fly --tello`). The moves are `actions.tello_*`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FlyConfig {
    /// The drone's command address (the real Tello: 192.168.10.1:8889).
    pub drone: SocketAddr,
    /// Local ports where the drone sends its state and its H.264 video.
    pub state_port: u16,
    pub video_port: u16,
    /// Reply timeouts: queries and mode commands, and moves (which take time to fly).
    pub reply_timeout_ms: u64,
    pub move_timeout_ms: u64,
    /// Tries of a command whose reply was lost (a move is resent only if it did not happen).
    pub retries: u32,
    /// No state sample for this long: the link is lost and the flight ends.
    pub link_timeout_ms: u64,
    /// No new camera frame for this long after a move: the flight ends.
    pub frame_timeout_ms: u64,
    /// Land below this battery percentage (and refuse to take off).
    pub min_battery: u32,
    /// Land after this many seconds in the air.
    pub max_flight_s: u64,
    /// Reward of a forward move and of a turn; a crash (real or marked) is -1.
    pub reward_forward: f32,
    pub reward_turn: f32,
    /// After a crash the drone turns this far (degrees, clockwise) and flies on.
    pub turn_after_crash_deg: i32,
    /// After a crash that stopped the motors: take off again (or end the flight, drone down).
    /// Defaulted so that run directories written before the key existed still load.
    #[serde(default = "default_retakeoff")]
    pub retakeoff: bool,
    /// While fine-tuning: write the weights every this many steps (and at the end).
    pub checkpoint_every: u64,
}

fn default_retakeoff() -> bool {
    true
}

impl Default for FlyConfig {
    fn default() -> Self {
        FlyConfig {
            drone: SocketAddr::from(([192, 168, 10, 1], 8889)),
            state_port: 8890,
            video_port: 11111,
            reply_timeout_ms: 1500,
            move_timeout_ms: 8000,
            retries: 3,
            link_timeout_ms: 1500,
            frame_timeout_ms: 3000,
            min_battery: 20,
            max_flight_s: 420,
            reward_forward: 1.0,
            reward_turn: 0.0,
            turn_after_crash_deg: 180,
            retakeoff: true,
            checkpoint_every: 25,
        }
    }
}
