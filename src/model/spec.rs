//! The network's shape as data: layer sizes from the config, parameter and MAC counts per
//! layer, and what each train type trains. Everything here is computed from the layers.

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

use super::config::ModelConfig;
use super::train_type::{TrainType, FC_LEVELS};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConvSpec {
    pub out: usize,
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
    /// A 3x3 stride-2 max-pool follows.
    pub pool: bool,
}

/// The AlexNetDuel topology: five convolutions, then two streams (advantage, value) of fc6..fc9
/// and an output layer each; Q = V + A - mean(A).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetSpec {
    pub input: [usize; 2],
    pub convs: Vec<ConvSpec>,
    /// Widths of fc6..fc9 (the same in both streams).
    pub fc: [usize; 4],
    pub actions: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LayerRow {
    pub name: String,
    /// Output shape (channels, height, width) or (features, 1, 1).
    pub output: (usize, usize, usize),
    pub params: usize,
    /// Multiply-accumulates of one forward pass for one image.
    pub macs: usize,
}

const POOL: (usize, usize) = (3, 2);

impl NetSpec {
    pub fn new(
        input: [usize; 2],
        convs: Vec<ConvSpec>,
        fc: [usize; 4],
        actions: usize,
    ) -> Result<Self> {
        let spec = NetSpec {
            input,
            convs,
            fc,
            actions,
        };
        if spec.convs.is_empty() || actions == 0 || fc.contains(&0) {
            bail!("the network needs at least one convolution, non-zero fc widths and actions");
        }
        let (mut h, mut w) = (input[0], input[1]);
        for (i, c) in spec.convs.iter().enumerate() {
            if h + 2 * c.pad < c.kernel || w + 2 * c.pad < c.kernel || c.stride == 0 {
                bail!(
                    "conv{} (kernel {}) does not fit its {h}x{w} input",
                    i + 1,
                    c.kernel
                );
            }
            (h, w) = (
                (h + 2 * c.pad - c.kernel) / c.stride + 1,
                (w + 2 * c.pad - c.kernel) / c.stride + 1,
            );
            if c.pool {
                if h < POOL.0 || w < POOL.0 {
                    bail!("the max-pool after conv{} needs at least 3x3, got {h}x{w}: use a larger input", i + 1);
                }
                (h, w) = ((h - POOL.0) / POOL.1 + 1, (w - POOL.0) / POOL.1 + 1);
            }
        }
        Ok(spec)
    }

    /// The network a `[model]` section describes over an input of `[height, width]` and
    /// `actions` outputs.
    pub fn from_model(m: &ModelConfig, input: [usize; 2], actions: usize) -> Result<Self> {
        for &p in &m.pool_after {
            if p == 0 || p > m.conv.len() {
                bail!(
                    "model.pool_after names conv{p}, but there are {} convolutions",
                    m.conv.len()
                );
            }
        }
        let convs = m
            .conv
            .iter()
            .enumerate()
            .map(|(i, &[out, kernel, stride, pad])| ConvSpec {
                out,
                kernel,
                stride,
                pad,
                pool: m.pool_after.contains(&(i + 1)),
            })
            .collect();
        NetSpec::new(input, convs, m.fc, actions)
    }

    /// The paper's network (SPEC section 2).
    pub fn paper(actions: usize) -> Self {
        let c = |out, kernel, stride, pad, pool| ConvSpec {
            out,
            kernel,
            stride,
            pad,
            pool,
        };
        NetSpec::new(
            [227, 227],
            vec![
                c(96, 11, 4, 0, true),
                c(256, 5, 1, 2, true),
                c(384, 3, 1, 1, false),
                c(384, 3, 1, 1, false),
                c(256, 3, 1, 1, true),
            ],
            [2048, 1024, 1024, 512],
            actions,
        )
        .expect("the paper's network is valid")
    }

    /// Convolution rows and the flattened size.
    fn conv_rows(&self) -> (Vec<LayerRow>, usize) {
        let mut rows = vec![];
        let (mut ch, mut h, mut w) = (3, self.input[0], self.input[1]);
        for (i, c) in self.convs.iter().enumerate() {
            let (oh, ow) = (
                (h + 2 * c.pad - c.kernel) / c.stride + 1,
                (w + 2 * c.pad - c.kernel) / c.stride + 1,
            );
            let fan_in = ch * c.kernel * c.kernel;
            rows.push(LayerRow {
                name: format!("conv{}", i + 1),
                output: (c.out, oh, ow),
                params: fan_in * c.out + c.out,
                macs: fan_in * c.out * oh * ow,
            });
            (ch, h, w) = (c.out, oh, ow);
            if c.pool {
                (h, w) = ((h - POOL.0) / POOL.1 + 1, (w - POOL.0) / POOL.1 + 1);
                rows.push(LayerRow {
                    name: format!("maxpool{}", i + 1),
                    output: (ch, h, w),
                    params: 0,
                    macs: 0,
                });
            }
        }
        (rows, ch * h * w)
    }

    /// Size of the flattened convolution output (fc6's input).
    pub fn flat(&self) -> usize {
        self.conv_rows().1
    }

    /// (input, output) of fc level `l` (0 = fc6 .. 4 = fc10) of a stream.
    pub fn fc_dims(&self, level: usize, value_stream: bool) -> (usize, usize) {
        let input = if level == 0 {
            self.flat()
        } else {
            self.fc[level - 1]
        };
        let output = match level {
            4 if value_stream => 1,
            4 => self.actions,
            l => self.fc[l],
        };
        (input, output)
    }

    /// Every layer: convolutions, pools, then both streams' fc levels (A before V).
    pub fn layers(&self) -> Vec<LayerRow> {
        let (mut rows, _) = self.conv_rows();
        for level in 0..FC_LEVELS {
            for (value, tag) in [(false, "a"), (true, "v")] {
                let (i, o) = self.fc_dims(level, value);
                rows.push(LayerRow {
                    name: format!("fc{}_{tag}", level + 6),
                    output: (o, 1, 1),
                    params: i * o + o,
                    macs: i * o,
                });
            }
        }
        rows
    }

    fn is_trained(name: &str, tt: TrainType) -> bool {
        match tt {
            TrainType::E2e => true,
            TrainType::Last(k) => name
                .strip_prefix("fc")
                .and_then(|s| s.split('_').next())
                .and_then(|n| n.parse::<usize>().ok())
                .is_some_and(|n| n - 6 >= FC_LEVELS - k),
        }
    }

    pub fn total_params(&self) -> usize {
        self.layers().iter().map(|r| r.params).sum()
    }

    pub fn trainable_params(&self, tt: TrainType) -> usize {
        self.layers()
            .iter()
            .filter(|r| Self::is_trained(&r.name, tt))
            .map(|r| r.params)
            .sum()
    }

    /// Forward multiply-accumulates of the trained layers for one image (the paper's FLOP
    /// column counts these for lastK).
    pub fn trainable_macs(&self, tt: TrainType) -> usize {
        self.layers()
            .iter()
            .filter(|r| Self::is_trained(&r.name, tt))
            .map(|r| r.macs)
            .sum()
    }

    pub fn total_macs(&self) -> usize {
        self.layers().iter().map(|r| r.macs).sum()
    }

    /// Width of the cached features at the cut of a train type: the flattened convolutions for
    /// last5, both streams' outputs of the last frozen level otherwise; None for e2e.
    pub fn feature_dim(&self, tt: TrainType) -> Option<usize> {
        match tt.frozen_fc_levels() {
            None => None,
            Some(0) => Some(self.flat()),
            Some(c) => Some(2 * self.fc[c - 1]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_counts_match_the_spec_to_the_digit() {
        for (actions, want) in [
            (25, [48_858_522, 7_358_490, 3_162_138, 1_062_938]),
            (3, [48_847_236, 7_347_204, 3_150_852, 1_051_652]),
        ] {
            let s = NetSpec::paper(actions);
            let got: Vec<usize> = ["e2e", "last4", "last3", "last2"]
                .iter()
                .map(|t| s.trainable_params(t.parse().unwrap()))
                .collect();
            assert_eq!(got, want, "{actions} actions");
            assert_eq!(s.total_params(), want[0]);
        }
    }

    #[test]
    fn paper_layer_table_matches_the_spec() {
        let s = NetSpec::paper(25);
        let rows = s.layers();
        let find = |n: &str| rows.iter().find(|r| r.name == n).unwrap().clone();
        assert_eq!(find("conv1").output, (96, 55, 55));
        assert_eq!(find("conv1").params, 34_944);
        assert_eq!(find("maxpool1").output, (96, 27, 27));
        assert_eq!(find("conv2").params, 614_656);
        assert_eq!(find("conv5").params, 884_992);
        assert_eq!(s.flat(), 9216);
        assert_eq!(find("fc6_a").params, 18_876_416);
        assert_eq!(find("fc10_a").params, 12_825);
        assert_eq!(find("fc10_v").params, 513);
    }

    #[test]
    fn paper_lastk_macs_match_the_paper_flop_column() {
        // The paper's FLOP column for lastK (7.35 M, 3.15 M, 1.06 M) is the trained layers'
        // forward multiply-accumulates, truncated to two decimals.
        let s = NetSpec::paper(25);
        let m = |t: &str| (s.trainable_macs(t.parse().unwrap()) as f64 / 1e4).floor() / 100.0;
        assert_eq!((m("last4"), m("last3"), m("last2")), (7.35, 3.15, 1.06));
    }

    #[test]
    fn presets_build_and_the_paper_preset_is_the_paper_net() {
        for name in ["paper", "cpu", "tiny"] {
            let spec = crate::config::Config::load(name, &[])
                .unwrap()
                .net_spec()
                .unwrap();
            assert!(spec.flat() > 0, "{name}");
        }
        assert_eq!(
            crate::config::Config::load("paper", &[])
                .unwrap()
                .net_spec()
                .unwrap(),
            NetSpec::paper(25)
        );
    }

    #[test]
    fn too_small_input_is_a_clear_error() {
        let e = NetSpec::new([40, 40], NetSpec::paper(25).convs, [8, 8, 8, 8], 25).unwrap_err();
        assert!(
            e.to_string().contains("use a larger input") || e.to_string().contains("does not fit"),
            "{e}"
        );
    }
}
