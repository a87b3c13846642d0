//! Checkpoints: safetensors (burn-store) with a navrl header in the safetensors metadata, so
//! other tools read the weights and navrl refuses a checkpoint that does not fit.

use std::io::Read;
use std::path::Path;

use anyhow::{bail, Context, Result};
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};

use super::net::AlexNetDuel;
use super::spec::NetSpec;
use super::train_type::TrainType;

const HEADER_KEY: &str = "navrl";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointHeader {
    pub preset: String,
    pub actions: usize,
    pub train_type: TrainType,
    pub net: NetSpec,
    /// Environment steps behind these weights.
    pub step: u64,
}

/// Writes weights and header; burn-store builds the file beside its target and renames it, so
/// a crash mid-write leaves the previous checkpoint intact.
pub fn save(model: &AlexNetDuel, header: &CheckpointHeader, path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut store = SafetensorsStore::from_file(path)
        .metadata(HEADER_KEY, serde_json::to_string(header)?)
        .overwrite(true);
    model
        .save_into(&mut store)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("cannot write checkpoint {}", path.display()))
}

/// The navrl header of a checkpoint, read from the safetensors header without the weights.
pub fn read_header(path: &Path) -> Result<CheckpointHeader> {
    let mut f = std::fs::File::open(path)
        .with_context(|| format!("cannot open checkpoint {}", path.display()))?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len)
        .with_context(|| format!("{} is not a safetensors file (too short)", path.display()))?;
    let n = u64::from_le_bytes(len);
    if n > 100 << 20 {
        bail!(
            "{} is not a safetensors file (header length {n})",
            path.display()
        );
    }
    let mut buf = vec![0u8; n as usize];
    f.read_exact(&mut buf)
        .with_context(|| format!("{} is truncated", path.display()))?;
    let json: serde_json::Value = serde_json::from_slice(&buf)
        .with_context(|| format!("{} has a corrupt header", path.display()))?;
    let text = json
        .get("__metadata__")
        .and_then(|m| m.get(HEADER_KEY))
        .and_then(|v| v.as_str())
        .with_context(|| {
            format!(
                "{} is not a navrl checkpoint (no navrl header)",
                path.display()
            )
        })?;
    serde_json::from_str(text)
        .with_context(|| format!("{} has a corrupt navrl header", path.display()))
}

/// Loads a checkpoint into a fresh model of `expect`; a different network (preset, input size,
/// widths) or action count is an error that says which.
pub fn load(
    path: &Path,
    expect: &NetSpec,
    device: &Device,
) -> Result<(AlexNetDuel, CheckpointHeader)> {
    let header = read_header(path)?;
    if header.actions != expect.actions {
        bail!(
            "checkpoint {} has {} actions but this config has {} (action spaces differ)",
            path.display(),
            header.actions,
            expect.actions
        );
    }
    if &header.net != expect {
        bail!(
            "checkpoint {} was trained with preset {:?} (input {:?}, fc {:?}), which does not match this config's network (input {:?}, fc {:?})",
            path.display(),
            header.preset,
            header.net.input,
            header.net.fc,
            expect.input,
            expect.fc
        );
    }
    let mut model = AlexNetDuel::init(expect, 0, device);
    apply(&mut model, SafetensorsStore::from_file(path), path, false)?;
    Ok((model, header))
}

/// Loads convolution weights from another safetensors file (e.g. ImageNet AlexNet) over a
/// model. Names are navrl's (`convs.{i}.weight`/`.bias`) or torchvision's `features.{0,3,6,8,10}`.
pub fn load_conv_weights(model: &mut AlexNetDuel, path: &Path) -> Result<usize> {
    let mut store = SafetensorsStore::from_file(path)
        .allow_partial(true)
        .with_regex(r"^convs\.");
    for (i, f) in [0, 3, 6, 8, 10].iter().enumerate() {
        store = store.with_key_remapping(format!(r"^features\.{f}\."), format!("convs.{i}."));
    }
    let applied = apply(model, store, path, true)?;
    if applied == 0 {
        bail!(
            "{} holds no convolution weights (expected convs.N.weight or features.N.weight)",
            path.display()
        );
    }
    Ok(applied)
}

fn apply(
    model: &mut AlexNetDuel,
    mut store: SafetensorsStore,
    path: &Path,
    partial: bool,
) -> Result<usize> {
    if !path.exists() {
        bail!("checkpoint {} does not exist", path.display());
    }
    let result = model
        .load_from(&mut store)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("cannot read {}", path.display()))?;
    if !result.errors.is_empty() {
        bail!(
            "{} does not fit the network: {}",
            path.display(),
            result
                .errors
                .iter()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    if !partial && !result.missing.is_empty() {
        bail!(
            "{} lacks tensors: {:?}",
            path.display(),
            result.missing.iter().map(|m| &m.0).collect::<Vec<_>>()
        );
    }
    Ok(result.applied.len())
}
