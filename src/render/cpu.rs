//! The CPU renderer `camera.renderer = "cpu"` gets: the column renderer for worlds of boxes
//! (fastest there, and its pictures are the oracle's bit for bit), the mesh column renderer for
//! worlds with meshes, chosen per scene.

use std::sync::Arc;

use anyhow::{bail, Result};

use super::column::ColumnRenderer;
use super::mesh_columns::MeshColumns;
use super::{Camera, Frame, Renderer, SceneId, ViewRenderer};
use crate::sim::{DronePose, TextureSet, World};

pub struct CpuRenderer {
    column: ColumnRenderer,
    mesh: MeshColumns,
    /// Per scene: whether it has meshes, and its id in that renderer.
    routes: Vec<(bool, SceneId)>,
}

impl CpuRenderer {
    pub fn new(camera: Camera, textures: Arc<TextureSet>) -> Self {
        CpuRenderer {
            column: ColumnRenderer::new(camera, textures.clone()),
            mesh: MeshColumns::new(camera, textures),
            routes: vec![],
        }
    }

    fn route(&self, scene: SceneId) -> Result<(&dyn ViewRenderer, SceneId)> {
        match self.routes.get(scene.0) {
            Some(&(true, id)) => Ok((&self.mesh, id)),
            Some(&(false, id)) => Ok((&self.column, id)),
            None => bail!("unknown scene {}", scene.0),
        }
    }
}

impl Renderer for CpuRenderer {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        let route = if world.triangles.is_empty() {
            (false, self.column.add_scene(world)?)
        } else {
            (true, self.mesh.add_scene(world)?)
        };
        self.routes.push(route);
        Ok(SceneId(self.routes.len() - 1))
    }

    fn views(&self) -> Option<&dyn ViewRenderer> {
        Some(self)
    }

    fn camera(&self) -> Camera {
        self.column.camera()
    }

    fn name(&self) -> String {
        match (
            self.routes.iter().any(|r| !r.0),
            self.routes.iter().any(|r| r.0),
        ) {
            (_, false) => self.column.name(),
            (false, true) => self.mesh.name(),
            (true, true) => format!("{} and {}", self.column.name(), self.mesh.name()),
        }
    }
}

impl ViewRenderer for CpuRenderer {
    fn draw(&self, scene: SceneId, pose: &DronePose, frame: &mut Frame) -> Result<()> {
        let (renderer, id) = self.route(scene)?;
        renderer.draw(id, pose, frame)
    }
}
