//! Flying a policy on a DJI Tello (`navrl fly --tello`), real or emulated: connect, stream,
//! take off, then at every step the newest frame, the policy's action (or the operator's), the
//! move; optionally fine-tuning the last layers in flight with the simulator's training loop.
//! Every ending lands: the operator, Ctrl-C, low battery, maximum time, link loss, an error or
//! a panic in the loop. Also the simulator-backed world of `navrl fake-tello`.

pub mod dataset;
pub mod emulator;
mod flight_hooks;
mod flights_csv;
pub mod from_flights;
pub mod keys;
mod policy;
pub mod safety;
mod session;
pub mod sim_world;
pub mod tello_env;
pub mod tui;

use std::time::Duration;

pub use flights_csv::{parse_flights, read_flights, FlightLine};
pub use keys::{Key, KeySource, ScriptedKeys, TerminalKeys};
pub use policy::TelloPolicy;
pub use safety::StopReason;
pub use session::{fly, FlightSummary, FlyArgs};
pub use sim_world::SimWorld;
pub use tello_env::TelloEnv;

use crate::config::FlyConfig;
use crate::tello::TelloConfig;

/// The driver's settings from the `[fly]` config section.
pub fn tello_config(cfg: &FlyConfig) -> TelloConfig {
    TelloConfig {
        drone: cfg.drone,
        state: ([0, 0, 0, 0], cfg.state_port).into(),
        reply_timeout: Duration::from_millis(cfg.reply_timeout_ms),
        move_timeout: Duration::from_millis(cfg.move_timeout_ms),
        retries: cfg.retries,
        link_timeout: Duration::from_millis(cfg.link_timeout_ms),
        ..TelloConfig::default()
    }
}
