//! `navrl export --onnx`: a run's policy (or any checkpoint) as an ONNX graph, for onnxruntime,
//! TensorRT and the other runtimes a drone's companion computer has. The network comes from
//! the checkpoint's own header, so no config is needed.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::durable;
use crate::model::{self, device_for, onnx, Backend, CheckpointHeader};
use crate::store::policy_weights;

/// Where the weights to export are: a run's policy, or a checkpoint file.
pub enum Source<'a> {
    Run(&'a Path),
    Checkpoint(&'a Path),
}

/// Writes `out`; returns the weights it read and their header.
pub fn export_onnx(from: Source, out: &Path) -> Result<(PathBuf, CheckpointHeader)> {
    let weights = match from {
        Source::Run(run) => policy_weights(run),
        Source::Checkpoint(p) => p.to_path_buf(),
    };
    let header = model::read_header(&weights)?;
    let device = device_for(Backend::Flex)?;
    let (net, header) = model::load(&weights, &header.net, &device)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    durable::write_file(out, onnx::export(&net, &header))?;
    Ok((weights, header))
}

/// `n` seeded random frames of the checkpoint's input size (RGB, row-major) and navrl's
/// Q-values for them: what another runtime must reproduce.
pub fn fixture(weights: &Path, n: usize) -> Result<(Vec<u8>, Vec<f32>)> {
    use rand::{Rng, SeedableRng};
    let header = model::read_header(weights)?;
    let device = device_for(Backend::Flex)?;
    let (net, h) = model::load(weights, &header.net, &device)?;
    let [hh, ww] = h.net.input;
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let frames: Vec<u8> = (0..n * hh * ww * 3).map(|_| rng.random()).collect();
    let views: Vec<&[u8]> = frames.chunks(hh * ww * 3).collect();
    let q = net
        .forward(model::frames_to_tensor(&views, ww, hh, &device))
        .into_data()
        .iter::<f32>()
        .collect();
    Ok((frames, q))
}
