//! Q-values of a batch of frames, as flights ask for them (probes, MSF, many drones acting):
//! on the CPU kernels the batch is cut into a share per core, each share's whole forward pass
//! on one thread with the kernels inline (the caller's and the kernels' pool's). At these
//! sizes one fork-join per small op leaves a core idle much of the time; a share per core
//! does not.
//! No op mixes the rows of a batch and the kernels cut their work per image, so a share's
//! Q-values are the whole batch's bit for bit (tested), and results do not depend on the cores.

use anyhow::{anyhow, Result};
use burn::prelude::*;

use super::input::frames_to_tensor;
use super::net::AlexNetDuel;
use navrl_kernels::{in_parallel, on_flex, threads};

/// Fewest frames a share is worth: below it a thread's start costs more than the share. Above
/// the kernels' few-images limit (4) too, so a share takes the whole batch's path and the
/// floats do not depend on the cores.
const MIN_SHARE: usize = 8;

/// Q-values of `frames` (`width` x `height` RGB), row by row: `[frames][actions]`.
pub fn q_values(
    model: &AlexNetDuel,
    frames: &[&[u8]],
    width: usize,
    height: usize,
    device: &Device,
) -> Result<Vec<f32>> {
    let shares = if on_flex(device) {
        threads().min(frames.len() / MIN_SHARE).max(1)
    } else {
        1
    };
    q_values_in(model, frames, width, height, device, shares)
}

/// [`q_values`] with the batch cut into `shares` (as even as the rows allow).
fn q_values_in(
    model: &AlexNetDuel,
    frames: &[&[u8]],
    width: usize,
    height: usize,
    device: &Device,
    shares: usize,
) -> Result<Vec<f32>> {
    let n = frames.len();
    let parts: Vec<&[&[u8]]> = (0..shares)
        .map(|i| &frames[i * n / shares..(i + 1) * n / shares])
        .collect();
    #[cfg(feature = "flex")]
    let head = on_flex(device)
        .then(|| super::head_slices::Head::of(model, 0))
        .flatten();
    let one = |part: &[&[u8]]| {
        let x = frames_to_tensor(part, width, height, device);
        let read = |t: Tensor<2>| {
            t.into_data()
                .try_into_vec::<f32>()
                .map_err(|e| anyhow!("reading Q-values: {e:?}"))
        };
        // The fc levels in slices where they lie: a few small layers cost less as kernel
        // calls than as tensors and ops through burn.
        #[cfg(feature = "flex")]
        if let Some(head) = &head {
            let flat = read(model.trunk(x, 0))?;
            return Ok(head.forward_flat(flat, part.len()));
        }
        read(model.forward(x))
    };
    let q = in_parallel(parts, one);
    Ok(q.into_iter().collect::<Result<Vec<_>>>()?.concat())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::model::{device_for, Backend, NetSpec};

    /// A preset's network from `seed` and `n` frames of made-up pixels, `i * mul % modulus`.
    fn net_and_frames(
        preset: &str,
        seed: u64,
        n: usize,
        [mul, modulus]: [usize; 2],
    ) -> (NetSpec, AlexNetDuel, Vec<u8>) {
        let dev = device_for(Backend::Flex).unwrap();
        let spec = Config::load(preset, &[]).unwrap().net_spec().unwrap();
        let [h, w] = spec.input;
        let model = AlexNetDuel::init(&spec, seed, &dev);
        let bytes = (0..n * 3 * h * w)
            .map(|i| (i * mul % modulus) as u8)
            .collect();
        (spec, model, bytes)
    }

    /// Acting's path (a few frames: the convolutions as `direct`'s implicit gemm, fc weight
    /// rows read straight) gives the batch path's Q-values up to the fc layers' order of the
    /// sums and the convolutions' (`direct`'s test), at every preset, and
    /// both give burn's forward.
    #[test]
    fn a_few_frames_give_the_batchs_q_values() {
        let dev = device_for(Backend::Flex).unwrap();
        for preset in ["tiny", "cpu", "paper"] {
            let (spec, model, bytes) = net_and_frames(preset, 7, 9, [37, 251]);
            let [h, w] = spec.input;
            let frames: Vec<&[u8]> = bytes.chunks(3 * h * w).collect();
            let batch = q_values_in(&model, &frames, w, h, &dev, 1).unwrap();
            let scale = batch.iter().fold(0f32, |m, q| m.max(q.abs())).max(1e-3);
            // The fc levels in slices give burn's forward, up to the dueling mean's sum order.
            let burn: Vec<f32> = model
                .forward(frames_to_tensor(&frames, w, h, &dev))
                .into_data()
                .try_into_vec()
                .unwrap();
            assert_eq!(burn.len(), batch.len());
            for (a, b) in batch.iter().zip(&burn) {
                assert!((a - b).abs() <= 1e-5 * scale, "{preset}: {a} vs burn's {b}");
            }
            for (at, n) in [(0, 1), (3, 2), (5, 4)] {
                let q = q_values_in(&model, &frames[at..at + n], w, h, &dev, 1).unwrap();
                let want = &batch[at * spec.actions..][..n * spec.actions];
                assert_eq!(q.len(), want.len());
                for (a, b) in q.iter().zip(want) {
                    assert!(
                        (a - b).abs() <= 1e-4 * scale,
                        "{preset}, {n} frames: {a} vs {b} (max |Q| {scale})"
                    );
                }
            }
        }
    }

    #[test]
    fn shares_give_the_whole_batch_bit_for_bit() {
        let dev = device_for(Backend::Flex).unwrap();
        for preset in ["tiny", "cpu"] {
            let (spec, model, bytes) = net_and_frames(preset, 5, 37, [31, 253]);
            let [h, w] = spec.input;
            let frames: Vec<&[u8]> = bytes.chunks(3 * h * w).collect();
            let whole = q_values_in(&model, &frames, w, h, &dev, 1).unwrap();
            assert_eq!(whole.len(), 37 * spec.actions);
            for shares in [2, 3, 5] {
                let cut = q_values_in(&model, &frames, w, h, &dev, shares).unwrap();
                assert!(
                    cut == whole,
                    "{preset}: {shares} shares differ from the whole batch"
                );
            }
        }
    }
}
