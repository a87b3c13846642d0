//! navrl: deep-RL indoor drone navigation with transfer learning.
//!
//! Layers, each importing only those below it: [`sim`], [`parallel`], [`tello`],
//! [`durable`], [`wire`] and [`interrupt`] at the bottom (over the `navrl-kernels` crate);
//! [`render`], [`model`] and [`tfevents`] over them; [`env`](mod@env) → [`rl`]; the aggregate
//! [`config`]; then the run layers [`store`], [`picture`], [`eval`], [`phase`] (the loop and
//! its hooks), [`fly`] and [`pipeline`] (the commands), and [`inputs`] (the fuzz targets) at
//! the top. ARCHITECTURE.md draws the edges, and `tests/architecture.rs` holds the code to
//! them.

#![deny(unsafe_code)]

pub mod config;
pub mod durable;
pub mod env;
pub mod eval;
pub mod fly;
pub mod inputs;
pub mod interrupt;
pub mod model;
pub mod parallel;
pub mod phase;
pub mod picture;
pub mod pipeline;
pub mod render;
pub mod rl;
pub mod sim;
pub mod store;
pub mod tello;
pub mod tfevents;
pub mod wire;
