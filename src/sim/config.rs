//! The `[drone]` and `[library]` sections: the drone's body and where worlds come from.

use std::path::PathBuf;

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DroneConfig {
    pub radius_m: f32,
    /// Flight altitude used for start poses that give none.
    pub altitude_m: f32,
    /// A translating move shorter than this counts as stuck (a collision).
    pub stuck_m: f32,
    /// Extra start poses per environment that training episodes reset to, drawn in free cells
    /// and never an MSF start (0: the listed starts only, as the original; the default keeps
    /// run directories written before the key existed loadable).
    #[serde(default)]
    pub train_starts: usize,
}

impl DroneConfig {
    pub fn validate(&self) -> Result<()> {
        if self.radius_m <= 0.0 {
            bail!("drone.radius_m must be positive");
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LibraryConfig {
    /// Extra folders of environment files; a file there replaces a built-in one of the same name.
    #[serde(default)]
    pub env_dirs: Vec<PathBuf>,
    /// Replaces every test environment's `unseen_fraction` (1.0: walls only from the texture
    /// families meta training never saw); absent: as each file says.
    #[serde(default)]
    pub unseen_fraction: Option<f32>,
    /// Domain randomisation of textures: every meta world is also built with this many
    /// re-drawn texture layouts (pool textures only), and each episode sees one of them.
    #[serde(default)]
    pub texture_variants: usize,
    /// The most triangles one environment's meshes may hold together (each costs about 100
    /// bytes with its collider and BVH); a larger scene is refused with both counts.
    #[serde(default = "default_max_mesh_triangles")]
    pub max_mesh_triangles: usize,
}

fn default_max_mesh_triangles() -> usize {
    super::mesh::DEFAULT_MAX_TRIANGLES
}

impl LibraryConfig {
    pub fn validate(&self) -> Result<()> {
        if let Some(f) = self.unseen_fraction {
            if !(0.0..=1.0).contains(&f) {
                bail!("library.unseen_fraction = {f} must lie in 0..=1");
            }
        }
        Ok(())
    }
}

impl Default for LibraryConfig {
    fn default() -> Self {
        LibraryConfig {
            env_dirs: vec![],
            unseen_fraction: None,
            texture_variants: 0,
            max_mesh_triangles: default_max_mesh_triangles(),
        }
    }
}
