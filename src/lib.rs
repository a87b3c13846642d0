//! navrl: deep-RL indoor drone navigation with transfer learning.
//!
//! Data flows one way: [`config`] → [`sim`] → [`render`] → [`env`](mod@env) → learning → [`pipeline`].
//! See ARCHITECTURE.md for what each module owns and may use.

pub mod config;
pub mod env;
pub mod eval;
pub mod fly;
pub mod interrupt;
pub mod model;
pub mod phase;
pub mod picture;
pub mod pipeline;
pub mod render;
pub mod rl;
pub mod sim;
pub mod store;
pub mod tello;
