//! Several renderers drawing one batch in parallel threads, each a share of the views. Mesa's
//! lavapipe drives about one core per device whatever its thread setting, so on a CPU two
//! devices render a batch of drones almost twice as fast as one.

use std::sync::Arc;

use anyhow::{anyhow, Result};

use super::{Camera, Frame, Renderer, SceneId};
use crate::sim::{DronePose, World};

pub struct SplitRenderer {
    parts: Vec<Box<dyn Renderer + Send>>,
    buffers: Vec<Vec<Frame>>,
}

impl SplitRenderer {
    pub fn new(parts: Vec<Box<dyn Renderer + Send>>) -> Self {
        assert!(!parts.is_empty(), "a split renderer needs a part");
        let buffers = parts.iter().map(|_| vec![]).collect();
        SplitRenderer { parts, buffers }
    }
}

impl Renderer for SplitRenderer {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        let mut id = None;
        for p in &mut self.parts {
            let got = p.add_scene(world.clone())?;
            if id.is_some_and(|i| i != got) {
                return Err(anyhow!("renderer parts disagree on scene ids"));
            }
            id = Some(got);
        }
        id.ok_or_else(|| anyhow!("no renderer part"))
    }

    fn render(&mut self, scene: SceneId, poses: &[DronePose], out: &mut Vec<Frame>) -> Result<()> {
        if poses.len() < 2 || self.parts.len() == 1 {
            return self.parts[0].render(scene, poses, out);
        }
        let share = poses.len().div_ceil(self.parts.len());
        let results: Vec<Result<()>> = std::thread::scope(|s| {
            let handles: Vec<_> = self
                .parts
                .iter_mut()
                .zip(self.buffers.iter_mut())
                .zip(poses.chunks(share))
                .map(|((part, buf), chunk)| s.spawn(move || part.render(scene, chunk, buf)))
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(anyhow!("a render thread panicked")))
                })
                .collect()
        });
        results.into_iter().collect::<Result<Vec<()>>>()?;
        out.resize_with(poses.len(), Frame::default);
        let mut i = 0;
        for buf in self.buffers.iter_mut().take(poses.len().div_ceil(share)) {
            for f in buf.iter_mut() {
                std::mem::swap(&mut out[i], f);
                i += 1;
            }
        }
        Ok(())
    }

    fn camera(&self) -> Camera {
        self.parts[0].camera()
    }

    fn name(&self) -> String {
        format!("{} x {}", self.parts.len(), self.parts[0].name())
    }
}
