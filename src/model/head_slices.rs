//! The fc levels of both streams and the dueling sum in plain slices on Flex, through the same
//! fc kernel burn's graph calls: a cached head's training step (`rl::head_step`) and acting
//! (`q_values`) run them without a graph. At 64 px a frame's eight small fc layers cost more
//! as eight tensors and ops through burn than as eight kernel calls.

use burn::nn::Linear;

use super::{AlexNetDuel, FC_LEVELS};
use navrl_kernels::{back_with_huge_pages, in_parallel, linear_forward, HostValues, FEW_ROWS};

/// One fc layer's weight `[k][n]` and bias `[n]`, where they lie.
pub struct Layer {
    pub w: HostValues,
    pub b: HostValues,
    pub k: usize,
    pub n: usize,
}

impl Layer {
    fn of(l: &Linear) -> Option<Layer> {
        let weight = l.weight.val();
        let [k, n] = weight.dims();
        let w = HostValues::of(&weight)?;
        back_with_huge_pages(w.values());
        Some(Layer {
            w,
            b: HostValues::of(&l.bias.as_ref()?.val())?,
            k,
            n,
        })
    }
}

/// The layers of a network after `cut`, per stream, on Flex.
pub struct Head {
    pub adv: Vec<Layer>,
    pub val: Vec<Layer>,
}

/// Each layer's output (after its ReLU, but for the last) for one stream, first to last.
pub type Activations = Vec<Vec<f32>>;

/// A stream's output: its last layer's.
pub fn last(acts: &Activations) -> &[f32] {
    acts.last().expect("the input is first")
}

impl Head {
    /// None off Flex (or for a layer without a bias): burn's ops take those.
    pub fn of(net: &AlexNetDuel, cut: usize) -> Option<Head> {
        let stream = |s: &[Linear]| {
            s[cut..FC_LEVELS]
                .iter()
                .map(Layer::of)
                .collect::<Option<Vec<_>>>()
        };
        Some(Head {
            adv: stream(&net.adv)?,
            val: stream(&net.val)?,
        })
    }

    /// Whether both heads read the same weights where they lie (the acting network's head
    /// and the trained one's between steps): one pass over the rows of both then serves.
    pub fn shares_weights(&self, other: &Head) -> bool {
        let same = |a: &[Layer], b: &[Layer]| {
            a.len() == b.len()
                && a.iter().zip(b).all(|(x, y)| {
                    std::ptr::eq(x.w.values(), y.w.values())
                        && std::ptr::eq(x.b.values(), y.b.values())
                })
        };
        same(&self.adv, &other.adv) && same(&self.val, &other.val)
    }

    /// Q-values `[m][actions]` of `m` feature rows (the advantage stream's half of each row
    /// first, as [`AlexNetDuel::head`] reads them), and each stream's activations: the rows
    /// of `blocks` one block after the other, each stream's half gathered straight from them.
    pub fn forward(&self, blocks: &[&[f32]], m: usize) -> (Vec<f32>, [Activations; 2]) {
        let w = blocks.iter().map(|b| b.len()).sum::<usize>() / m / 2;
        let half = |off: usize| -> Vec<f32> {
            let mut x = Vec::with_capacity(m * w);
            for row in blocks.iter().flat_map(|b| b.chunks_exact(2 * w)) {
                x.extend_from_slice(&row[off..off + w]);
            }
            x
        };
        self.streams(half(0), half(w), m)
    }

    /// Q-values `[m][actions]` of `m` rows of flattened convolutions, which both streams read
    /// (a head from cut 0, as [`AlexNetDuel::forward`] runs it).
    pub fn forward_flat(&self, flat: Vec<f32>, m: usize) -> Vec<f32> {
        self.streams(flat.clone(), flat, m).0
    }

    fn streams(
        &self,
        adv_in: Vec<f32>,
        val_in: Vec<f32>,
        m: usize,
    ) -> (Vec<f32>, [Activations; 2]) {
        let run = |layers: &[Layer], x: Vec<f32>| -> Activations {
            let mut acts: Activations = Vec::with_capacity(layers.len() + 1);
            acts.push(x);
            for (i, l) in layers.iter().enumerate() {
                let x = last(&acts);
                let mut y = linear_forward(x, l.w.values(), l.b.values(), m, l.k, l.n);
                if i + 1 < layers.len() {
                    y.iter_mut().for_each(|v| *v = v.max(0.0));
                }
                acts.push(y);
            }
            acts
        };
        // A few rows (acting's, which the fc kernel reads straight): each stream whole on its
        // own core, one fork for the head instead of one per layer, where each layer's join
        // cost as much as a small layer's work saved (fc8 and fc9 ran no faster on two threads
        // than on one). Every output's sum runs the same way on one thread as
        // over several, so the floats are the same.
        let [adv, val]: [Activations; 2] = if m <= FEW_ROWS {
            let both = in_parallel(vec![(&self.adv, adv_in), (&self.val, val_in)], |(l, x)| {
                run(l, x)
            });
            both.try_into().expect("two streams in, two out")
        } else {
            [run(&self.adv, adv_in), run(&self.val, val_in)]
        };
        let (a, v) = (last(&adv), last(&val));
        let actions = a.len() / m;
        let mut q = Vec::with_capacity(a.len());
        for (row, &v) in a.chunks_exact(actions).zip(v) {
            let mean = row.iter().sum::<f32>() / actions as f32;
            q.extend(row.iter().map(|&x| (v + x) - mean));
        }
        (q, [adv, val])
    }
}
