//! Camera frames to network input: u8 RGB (H x W x 3) to [batch, 3, H, W] floats in [0, 1],
//! standardised per image: (x - mean) / max(std, 1/sqrt(n)), as TensorFlow's
//! `per_image_standardization` in the original.

use burn::prelude::*;

use navrl_kernels::widest;

widest!(
    /// Writes one standardised image in CHW order into `out` (length 3 * H * W).
    pub standardize_into => standardize_with(frame: &[u8], out: &mut [f32])
);

#[inline(always)]
fn standardize_with(frame: &[u8], out: &mut [f32]) {
    let n = frame.len();
    let hw = n / 3;
    // Integer sums are exact. In u32 over runs short enough not to overflow (4096 x 255^2 <
    // 2^32), which vectorise where u64 products did not: a 64-px frame's sums took as long
    // as its first convolution's packing.
    let (sum, sq) = frame.chunks(4096).fold((0u64, 0u64), |(s, q), run| {
        let (rs, rq) = run.iter().fold((0u32, 0u32), |(s, q), &b| {
            (s + b as u32, q + b as u32 * b as u32)
        });
        (s + rs as u64, q + rq as u64)
    });
    let mean = sum as f64 / (255.0 * n as f64);
    let std = (sq as f64 / (255.0 * 255.0 * n as f64) - mean * mean)
        .max(0.0)
        .sqrt()
        .max(1.0 / (n as f64).sqrt());
    // (b / 255 - mean) / std as one multiply-add per value
    let scale = (1.0 / (255.0 * std)) as f32;
    let shift = (-mean / std) as f32;
    let (r, rest) = out[..n].split_at_mut(hw);
    let (g, b) = rest.split_at_mut(hw);
    for (((px, r), g), b) in frame.chunks_exact(3).zip(r).zip(g).zip(b) {
        *r = px[0] as f32 * scale + shift;
        *g = px[1] as f32 * scale + shift;
        *b = px[2] as f32 * scale + shift;
    }
}

/// A batch of frames as the network's input tensor.
pub fn frames_to_tensor(
    frames: &[&[u8]],
    width: usize,
    height: usize,
    device: &Device,
) -> Tensor<4> {
    let per = 3 * width * height;
    let mut data = vec![0f32; per * frames.len()];
    for (f, chunk) in frames.iter().zip(data.chunks_exact_mut(per)) {
        standardize_into(f, chunk);
    }
    Tensor::from_data(
        TensorData::new(data, [frames.len(), 3, height, width]),
        device,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardised_image_has_zero_mean_unit_std_and_chw_order() {
        let frame: Vec<u8> = (0..4 * 3 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let mut out = vec![0.0; frame.len()];
        standardize_into(&frame, &mut out);
        let n = out.len() as f32;
        let mean = out.iter().sum::<f32>() / n;
        let var = out.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / n;
        assert!(
            mean.abs() < 1e-5 && (var - 1.0).abs() < 1e-4,
            "{mean} {var}"
        );
        // Pixel 1's green channel lands in plane 1 at index 1.
        assert!(out[12 + 1] > out[12]);
        let flat = vec![128u8; 27];
        let mut o = vec![1.0; 27];
        standardize_into(&flat, &mut o);
        assert!(
            o.iter().all(|x| x.abs() < 1e-6),
            "a flat image must not blow up"
        );
    }
}
