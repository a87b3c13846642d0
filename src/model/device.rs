//! Backends are cargo features; the config names one and this picks its device.

use anyhow::{bail, Result};
use burn::prelude::Device;

use super::config::{Backend, ModelConfig};

/// The device of a backend: flex (pure-Rust CPU, default), tch (libtorch CPU, feature `tch`),
/// cuda (feature `cuda`).
pub fn device_for(backend: Backend) -> Result<Device> {
    match backend {
        #[cfg(feature = "flex")]
        Backend::Flex => Ok(Device::flex()),
        // Deprecated in burn 0.22 but still the fastest CPU backend here (PyTorch's kernels).
        #[cfg(feature = "tch")]
        #[allow(deprecated)]
        Backend::Tch => Ok(Device::libtorch()),
        #[cfg(feature = "cuda")]
        Backend::Cuda => Ok(Device::cuda(0)),
        #[allow(unreachable_patterns)]
        other => {
            bail!("backend \"{other}\" is not compiled in: rebuild with `--features {other}`")
        }
    }
}

/// The device of a `[model]` section, with the CPU kernels' thread count applied.
pub fn device_of(model: &ModelConfig) -> Result<Device> {
    super::kernels::set_threads(model.threads);
    device_for(model.backend)
}
