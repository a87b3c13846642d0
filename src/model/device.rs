//! Backends are cargo features; the config names one and this picks its device.

use anyhow::{bail, Result};
use burn::prelude::Device;

/// The device of a backend name: "flex" (pure-Rust CPU, default), "tch" (libtorch CPU,
/// feature `tch`), "cuda" (feature `cuda`).
pub fn device_for(backend: &str) -> Result<Device> {
    match backend {
        #[cfg(feature = "flex")]
        "flex" => Ok(Device::flex()),
        // Deprecated in burn 0.22 but still the fastest CPU backend here (PyTorch's kernels).
        #[cfg(feature = "tch")]
        #[allow(deprecated)]
        "tch" => Ok(Device::libtorch()),
        #[cfg(feature = "cuda")]
        "cuda" => Ok(Device::cuda(0)),
        #[allow(unreachable_patterns)]
        "flex" | "tch" | "cuda" => {
            bail!("backend {backend:?} is not compiled in: rebuild with `--features {backend}`")
        }
        other => bail!("unknown backend {other:?} (flex, tch or cuda)"),
    }
}
