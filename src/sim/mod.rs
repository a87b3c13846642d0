//! The simulator: environment files, worlds of boxes and meshes with parry colliders, textures, and a
//! drone that moves by swept steps. Deterministic: nothing here reads a clock or global RNG.
//!
//! World coordinates: x east, y north, z up, in metres; yaw counter-clockwise from +x. The
//! first line of a floor plan is its northmost row.

mod config;
mod drone;
mod envfile;
mod library;
pub mod mesh;
mod texture;
mod world;

pub use config::{DroneConfig, LibraryConfig};
pub use drone::{Collision, Drone, DronePose, MoveOutcome};
pub use envfile::{
    default_legend, parse_env, BlockSpec, EnvFileError, EnvSpec, Furniture, Inside, Light, Role,
    StartSpec,
};
pub use library::{Library, BUILTIN as BUILTIN_ENVS};
pub use parry3d::math::Vec3;
pub use texture::{
    image_texel, texel_coord, texel_index, TextureSet, CEILING_LAYER, FLOOR_LAYER, IMAGE_SIZE,
    TEXTURE_SIZE,
};
pub use world::{Block, BlockKind, OnImage, Tri, World};
