//! The `[model]` section: the network's layers and the backend that runs it.

use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Convolutions in order: [out_channels, kernel, stride, padding].
    pub conv: Vec<[usize; 4]>,
    /// 1-based indices of the convolutions followed by a 3x3 stride-2 max-pool.
    pub pool_after: Vec<usize>,
    /// Widths of fc6..fc9 in each stream.
    pub fc: [usize; 4],
    /// "flex" (pure-Rust CPU), "tch" (libtorch; feature tch) or "cuda" (feature cuda).
    pub backend: Backend,
    /// Optional safetensors file of convolution weights loaded over the random initialisation.
    #[serde(default)]
    pub conv_weights: Option<PathBuf>,
    /// Cores the flex kernels may use (0: all). Results do not depend on it.
    #[serde(default)]
    pub threads: usize,
}

/// The burn backend a run computes on; each but flex is a cargo feature.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    Flex,
    Tch,
    Cuda,
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Backend::Flex => "flex",
            Backend::Tch => "tch",
            Backend::Cuda => "cuda",
        })
    }
}

impl std::str::FromStr for Backend {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        match s {
            "flex" => Ok(Backend::Flex),
            "tch" => Ok(Backend::Tch),
            "cuda" => Ok(Backend::Cuda),
            _ => anyhow::bail!("unknown backend {s:?} (flex, tch or cuda)"),
        }
    }
}
