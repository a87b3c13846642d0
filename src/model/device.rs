//! Backends are cargo features; the config names one and this picks its device.

use anyhow::{anyhow, bail, Result};
use burn::prelude::{Device, Tensor};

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
    navrl_kernels::set_threads(model.threads);
    device_for(model.backend)
}

/// A tensor's f32 values in row-major order, moved out of its data rather than copied where
/// the bytes allow.
pub fn tensor_values<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| anyhow!("reading a tensor: {e:?}"))
}
