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
use crate::durable;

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

/// Writes weights and header through [`crate::durable`]: built in memory, written beside the
/// target, synced and renamed, so a kill or a full disk mid-write leaves the previous
/// checkpoint intact.
pub fn save(model: &AlexNetDuel, header: &CheckpointHeader, path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let bytes =
        to_bytes(model, header).with_context(|| format!("cannot write {}", path.display()))?;
    durable::write_file(path, &bytes)
}

/// A checkpoint's bytes: the safetensors file [`save`] writes.
pub fn to_bytes(model: &AlexNetDuel, header: &CheckpointHeader) -> Result<Vec<u8>> {
    let mut store =
        SafetensorsStore::from_bytes(None).metadata(HEADER_KEY, serde_json::to_string(header)?);
    model
        .save_into(&mut store)
        .map_err(|e| anyhow::anyhow!("cannot serialise the weights: {e}"))?;
    store
        .get_bytes()
        .map_err(|e| anyhow::anyhow!("cannot serialise the weights: {e}"))
}

/// The navrl header of a checkpoint, read from the safetensors header without the weights.
pub fn read_header(path: &Path) -> Result<CheckpointHeader> {
    let mut f = std::fs::File::open(path)
        .with_context(|| format!("cannot open checkpoint {}", path.display()))?;
    let size = f
        .metadata()
        .with_context(|| format!("cannot open checkpoint {}", path.display()))?
        .len();
    let mut len = [0u8; 8];
    f.read_exact(&mut len)
        .with_context(|| format!("{} is not a safetensors file (too short)", path.display()))?;
    let n = header_len(len, size, path)?;
    let mut buf = vec![0u8; n];
    f.read_exact(&mut buf)
        .with_context(|| format!("{} is truncated", path.display()))?;
    parse_header(&buf, path)
}

/// The JSON header's length from the file's first 8 bytes, checked against the file's size
/// (a length that lies is an error, not an allocation) and safetensors' own 100 MB limit.
fn header_len(len: [u8; 8], size: u64, path: &Path) -> Result<usize> {
    let n = u64::from_le_bytes(len);
    if n > 100 << 20 || n > size.saturating_sub(8) {
        bail!(
            "{} is not a safetensors file (header length {n} in a file of {size} bytes)",
            path.display()
        );
    }
    Ok(n as usize)
}

/// The navrl header from a safetensors JSON header.
fn parse_header(json: &[u8], path: &Path) -> Result<CheckpointHeader> {
    let json: serde_json::Value = serde_json::from_slice(json)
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

/// The navrl header of a checkpoint held in memory (`path` names it in errors).
pub fn header_of_bytes(bytes: &[u8], path: &Path) -> Result<CheckpointHeader> {
    let len: [u8; 8] = bytes
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .with_context(|| format!("{} is not a safetensors file (too short)", path.display()))?;
    let n = header_len(len, bytes.len() as u64, path)?;
    parse_header(&bytes[8..8 + n], path)
}

/// Loads a checkpoint into a fresh model of `expect`; a different network (preset, input size,
/// widths) or action count is an error that says which.
pub fn load(
    path: &Path,
    expect: &NetSpec,
    device: &Device,
) -> Result<(AlexNetDuel, CheckpointHeader)> {
    load_bytes(read_checkpoint(path)?, path, expect, device)
}

/// The whole file, read into memory rather than mapped: a checkpoint from elsewhere cannot
/// change under the loader, and every length in it is checked against what was read.
fn read_checkpoint(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("cannot open checkpoint {}", path.display()))
}

/// [`load`] of a checkpoint's bytes (`path` names it in errors).
pub fn load_bytes(
    bytes: Vec<u8>,
    path: &Path,
    expect: &NetSpec,
    device: &Device,
) -> Result<(AlexNetDuel, CheckpointHeader)> {
    let header = header_of_bytes(&bytes, path)?;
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
    apply(
        &mut model,
        SafetensorsStore::from_bytes(Some(bytes)),
        path,
        false,
    )?;
    Ok((model, header))
}

/// Loads convolution weights from another safetensors file (e.g. ImageNet AlexNet) over a
/// model. Names are navrl's (`convs.{i}.weight`/`.bias`) or torchvision's `features.{0,3,6,8,10}`.
pub fn load_conv_weights(model: &mut AlexNetDuel, path: &Path) -> Result<usize> {
    let mut store = SafetensorsStore::from_bytes(Some(read_checkpoint(path)?))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> (NetSpec, Device, Vec<u8>) {
        let cfg = crate::config::Config::load("tiny", &[]).unwrap();
        let spec = cfg.net_spec().unwrap();
        let device = crate::model::device_of(&cfg.model).unwrap();
        let m = AlexNetDuel::init(&spec, 1, &device);
        let header = CheckpointHeader {
            preset: "tiny".into(),
            actions: spec.actions,
            train_type: TrainType::E2e,
            net: spec.clone(),
            step: 3,
        };
        let bytes = to_bytes(&m, &header).unwrap();
        (spec, device, bytes)
    }

    /// The safetensors JSON header of `bytes`, edited by `edit`, written back with its length.
    fn with_header(bytes: &[u8], edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let mut json: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
        edit(&mut json);
        let text = serde_json::to_vec(&json).unwrap();
        let mut out = (text.len() as u64).to_le_bytes().to_vec();
        out.extend(text);
        out.extend(&bytes[8 + n..]);
        out
    }

    #[test]
    fn headers_that_lie_are_errors_naming_the_file() {
        let (spec, device, good) = tiny();
        let p = Path::new("lies.safetensors");
        assert_eq!(
            load_bytes(good.clone(), p, &spec, &device).unwrap().1.step,
            3
        );
        let first_tensor = |j: &serde_json::Value| {
            j.as_object()
                .unwrap()
                .keys()
                .find(|k| *k != "__metadata__")
                .unwrap()
                .clone()
        };
        let mut huge = good.clone();
        huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
        let mut past_end = good.clone();
        past_end[..8].copy_from_slice(&(good.len() as u64).to_le_bytes());
        let cases: Vec<(&str, Vec<u8>)> = vec![
            ("a header length past the file", huge),
            ("a header length of the whole file", past_end),
            ("truncated data", good[..good.len() - 100].to_vec()),
            (
                "offsets past the data",
                with_header(&good, |j| {
                    let k = first_tensor(j);
                    j[&k]["data_offsets"] = serde_json::json!([0, 1u64 << 40]);
                }),
            ),
            (
                "a shape that is not its bytes",
                with_header(&good, |j| {
                    let k = first_tensor(j);
                    j[&k]["shape"] = serde_json::json!([1u64 << 31, 1u64 << 31]);
                }),
            ),
            (
                "another dtype",
                with_header(&good, |j| {
                    let k = first_tensor(j);
                    j[&k]["dtype"] = serde_json::json!("I8");
                }),
            ),
            ("not JSON", {
                let mut b = good.clone();
                b[8] = b'!';
                b
            }),
            (
                "no navrl header",
                with_header(&good, |j| {
                    j["__metadata__"]
                        .as_object_mut()
                        .unwrap()
                        .remove(HEADER_KEY);
                }),
            ),
        ];
        for (what, bytes) in cases {
            let e = load_bytes(bytes, p, &spec, &device).unwrap_err();
            assert!(
                format!("{e:#}").contains("lies.safetensors"),
                "{what}: {e:#}"
            );
        }
    }
}
