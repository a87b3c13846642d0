//! The environment library: the built-in environments (compiled in from `assets/envs`) and any
//! user folders of environment files.

use std::path::Path;

use anyhow::{bail, Context, Result};

use super::config::LibraryConfig;
use super::envfile::{parse_env, EnvSpec, Role};
use super::mesh::{load_bytes, scenes, MeshError, DEFAULT_MAX_TRIANGLES};

macro_rules! builtin {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../../assets/envs/", $name, ".toml")))),*]
    };
}

/// Built-in environment files: the paper's 8 meta environments (named as in the original code)
/// and its 3 test environments, then the mesh worlds (2 meta, 1 test), whose meshes
/// [`scenes`] generates.
pub const BUILTIN: &[(&str, &str)] = builtin!(
    "pyramid",
    "frogeyes",
    "updown",
    "long",
    "vanleer",
    "complex_indoor",
    "techno",
    "gt",
    "cloud",
    "condo",
    "twisty",
    "atrium",
    "ramp_hall",
    "apartment",
);

#[derive(Debug)]
pub struct Library {
    pub envs: Vec<EnvSpec>,
}

impl Library {
    /// The library a config names: [`Library::load_within`] its folders and mesh budget.
    pub fn from_config(cfg: &LibraryConfig) -> Result<Library> {
        Self::load_within(&cfg.env_dirs, cfg.max_mesh_triangles)
    }

    /// [`Library::load_within`] the default mesh budget.
    pub fn load(extra_dirs: &[impl AsRef<Path>]) -> Result<Library> {
        Self::load_within(extra_dirs, DEFAULT_MAX_TRIANGLES)
    }

    /// The built-in environments, then the `*.toml` files of each folder in order; a file whose
    /// `name` matches an earlier environment replaces it. The meshes a file names are read
    /// from its folder, at most `max_triangles` for one environment of a folder.
    pub fn load_within(extra_dirs: &[impl AsRef<Path>], max_triangles: usize) -> Result<Library> {
        let mut envs: Vec<EnvSpec> = Vec::new();
        for (name, text) in BUILTIN {
            let file = format!("assets/envs/{name}.toml");
            let mut spec = parse_env(&file, text)?;
            // Generated and small (a few thousand triangles each): not held to the budget.
            spec.attach_meshes_with(Path::new(&file), DEFAULT_MAX_TRIANGLES, &|e, budget| {
                let path = Path::new("assets/envs").join(&e.file);
                let bytes = scenes::file(&e.file).ok_or_else(|| MeshError::Parse {
                    file: path.clone(),
                    message: "no built-in mesh of this name".into(),
                })?;
                load_bytes(e, Path::new("assets/envs"), path, &bytes, budget)
            })?;
            envs.push(spec);
        }
        for dir in extra_dirs {
            let dir = dir.as_ref();
            let mut files: Vec<_> = std::fs::read_dir(dir)
                .with_context(|| format!("cannot read environment folder {}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect();
            files.sort();
            for path in files {
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                let mut spec = parse_env(&path.display().to_string(), &text)?;
                spec.attach_meshes(&path, max_triangles)?;
                match envs.iter_mut().find(|e| e.name == spec.name) {
                    Some(slot) => *slot = spec,
                    None => envs.push(spec),
                }
            }
        }
        Ok(Library { envs })
    }

    pub fn get(&self, name: &str) -> Result<&EnvSpec> {
        match self.envs.iter().find(|e| e.name.eq_ignore_ascii_case(name)) {
            Some(e) => Ok(e),
            None => {
                let names: Vec<&str> = self.envs.iter().map(|e| e.name.as_str()).collect();
                bail!(
                    "no environment named {name:?}; the library has: {}",
                    names.join(", ")
                )
            }
        }
    }

    pub fn with_role(&self, role: Role) -> impl Iterator<Item = &EnvSpec> {
        self.envs.iter().filter(move |e| e.role == role)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Drone, TextureSet, World};

    #[test]
    fn builtin_library_has_10_meta_and_4_test_envs_with_free_starts_inside() {
        let lib = Library::load(&[] as &[&str]).unwrap();
        let metas: Vec<_> = lib.with_role(Role::Meta).map(|e| e.name.as_str()).collect();
        let (boxes, meshes) = metas.split_at(8);
        assert!(boxes.iter().all(|n| lib.get(n).unwrap().meshes.is_empty()));
        assert_eq!(meshes, ["atrium", "ramp_hall"]);
        // The presets train on the paper's eight, so the mesh worlds change none of its tables.
        for preset in ["paper", "cpu", "tiny", "tello"] {
            let cfg = crate::config::Config::load(preset, &[]).unwrap();
            assert_eq!(cfg.meta.envs, boxes, "{preset}");
        }
        let tests: Vec<_> = lib.with_role(Role::Test).map(|e| e.name.as_str()).collect();
        assert_eq!(tests, ["cloud", "condo", "twisty", "apartment"]);
        let tex = TextureSet::builtin().unwrap();
        let drone = Drone {
            radius: 0.15,
            stuck_m: 0.02,
        };
        for spec in &lib.envs {
            let world = World::build(spec, &tex);
            assert!(spec.starts.len() >= 3, "{}", spec.name);
            for s in &spec.starts {
                let p = parry3d::math::Vec3::new(s.x, s.y, s.z.unwrap_or(1.2));
                assert!(
                    !drone.overlaps(&world, p),
                    "{}: start {s:?} overlaps a block",
                    spec.name
                );
                if !spec.meshes.is_empty() {
                    assert!(world.encloses(p), "{}: start {s:?} is outside", spec.name);
                }
            }
        }
    }

    #[test]
    fn unseen_texture_mix_follows_the_spec() {
        let lib = Library::load(&[] as &[&str]).unwrap();
        let tex = TextureSet::builtin().unwrap();
        for (name, want) in [("cloud", 0.0), ("condo", 0.25), ("twisty", 0.5)] {
            let w = World::build(lib.get(name).unwrap(), &tex);
            assert!(
                (w.unseen_share - want).abs() < 0.08,
                "{name}: {}",
                w.unseen_share
            );
        }
        for spec in lib.with_role(Role::Meta) {
            let w = World::build(spec, &tex);
            assert!(
                w.blocks.iter().all(|b| !tex.unseen.contains(&b.layer)),
                "{}",
                spec.name
            );
            assert!(
                w.triangles.iter().all(|t| !tex.unseen.contains(&t.layer)),
                "{}",
                spec.name
            );
        }
        // The apartment's floor and outer walls: about half of its surface.
        let w = World::build(lib.get("apartment").unwrap(), &tex);
        assert!((0.4..0.55).contains(&w.unseen_share), "{}", w.unseen_share);
    }

    #[test]
    fn user_folder_adds_and_replaces_environments() {
        let dir = tempfile::tempdir().unwrap();
        let text = BUILTIN[0]
            .1
            .replace("name = \"pyramid\"", "name = \"mine\"");
        std::fs::write(dir.path().join("mine.toml"), text).unwrap();
        let lib = Library::load(&[dir.path()]).unwrap();
        assert_eq!(lib.envs.len(), BUILTIN.len() + 1);
        assert!(lib.get("mine").is_ok());
        std::fs::write(dir.path().join("broken.toml"), "name = 3").unwrap();
        let err = Library::load(&[dir.path()]).unwrap_err();
        assert!(format!("{err:#}").contains("broken.toml:1"), "{err:#}");
    }
}
