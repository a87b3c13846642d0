//! Max-pooling over NCHW f32 data without padding, remembering where each maximum came from
//! so the backward pass is a scatter.

use super::threads::{batch_chunks, for_each, per_chunk};

/// Pooled planes a chunk aims for, in bytes of input.
const CHUNK_BYTES: usize = 1 << 20;

/// The shape of one max-pool: input [batch, channels, h, w], a `kernel` x `kernel` window every
/// `stride` pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PoolGeometry {
    pub batch: usize,
    pub channels: usize,
    pub h: usize,
    pub w: usize,
    pub kernel: usize,
    pub stride: usize,
    pub oh: usize,
    pub ow: usize,
}

impl PoolGeometry {
    /// `None` when the window does not fit the input (or the stride is zero).
    pub fn new(x: [usize; 4], kernel: usize, stride: usize) -> Option<Self> {
        let [batch, channels, h, w] = x;
        if stride == 0 || kernel == 0 || h < kernel || w < kernel {
            return None;
        }
        Some(PoolGeometry {
            batch,
            channels,
            h,
            w,
            kernel,
            stride,
            oh: (h - kernel) / stride + 1,
            ow: (w - kernel) / stride + 1,
        })
    }

    pub fn out_len(&self) -> usize {
        self.batch * self.channels * self.oh * self.ow
    }

    fn chunks(&self) -> Vec<(usize, usize)> {
        batch_chunks(self.batch, self.channels * self.h * self.w * 4, CHUNK_BYTES)
    }
}

/// The pooled output, and with `indices` the flat input index of each maximum (the first of
/// equal values, as burn's pool picks).
pub fn forward(g: &PoolGeometry, x: &[f32], indices: bool) -> (Vec<f32>, Option<Vec<u32>>) {
    let (plane, out_plane) = (g.h * g.w, g.oh * g.ow);
    let per_image = g.channels * out_plane;
    let mut y = vec![0.0; g.out_len()];
    let mut idx = vec![0u32; if indices { g.out_len() } else { 0 }];
    let chunks = g.chunks();
    let ys = per_chunk(&mut y, &chunks, per_image);
    let is = per_chunk(&mut idx, &chunks, if indices { per_image } else { 0 });
    for_each(
        ys.into_iter().zip(is).collect(),
        g.out_len() * g.kernel * g.kernel,
        |(((b0, images), ys), (_, is))| {
            let mut rows = vec![0.0; if indices { 0 } else { g.w }];
            for p in 0..images * g.channels {
                let base = (b0 * g.channels + p) * plane;
                let src = &x[base..][..plane];
                let dst = &mut ys[p * out_plane..][..out_plane];
                if !indices {
                    plane_maxima(g, src, &mut rows, dst);
                    continue;
                }
                for oy in 0..g.oh {
                    for ox in 0..g.ow {
                        let (mut best, mut at) = (f32::NEG_INFINITY, 0);
                        for ky in 0..g.kernel {
                            let row = (oy * g.stride + ky) * g.w + ox * g.stride;
                            for (kx, &v) in src[row..][..g.kernel].iter().enumerate() {
                                if v > best {
                                    (best, at) = (v, row + kx);
                                }
                            }
                        }
                        let o = oy * g.ow + ox;
                        dst[o] = best;
                        is[p * out_plane + o] = (base + at) as u32;
                    }
                }
            }
        },
    );
    (y, indices.then_some(idx))
}

/// One plane's maxima without their places (acting's pool): the window's rows reduced column
/// by column first (contiguous, so vectorised and free of the data-dependent branches that
/// tracking a place takes), then each window's columns. NaNs are passed over as the
/// place-keeping loop passes them (`max` takes the other operand).
fn plane_maxima(g: &PoolGeometry, src: &[f32], rows: &mut [f32], dst: &mut [f32]) {
    for (oy, out) in dst.chunks_mut(g.ow).enumerate() {
        rows.fill(f32::NEG_INFINITY);
        for ky in 0..g.kernel {
            let line = &src[(oy * g.stride + ky) * g.w..][..g.w];
            for (r, &v) in rows.iter_mut().zip(line) {
                *r = r.max(v);
            }
        }
        for (ox, o) in out.iter_mut().enumerate() {
            *o = rows[ox * g.stride..][..g.kernel]
                .iter()
                .fold(f32::NEG_INFINITY, |m, &v| m.max(v));
        }
    }
}

/// The input's gradient: each output's gradient added at the input its maximum came from.
pub fn backward(g: &PoolGeometry, indices: &[u32], dy: &[f32]) -> Vec<f32> {
    let (per_in, per_out) = (g.channels * g.h * g.w, g.channels * g.oh * g.ow);
    let mut dx = vec![0.0; g.batch * per_in];
    let chunks = g.chunks();
    let work = per_chunk(&mut dx, &chunks, per_in);
    // A maximum stays inside its own image, so each chunk scatters into its own slice.
    for_each(work, dy.len(), |((b0, images), dx)| {
        let outs = b0 * per_out..(b0 + images) * per_out;
        let base = b0 * per_in;
        for (&i, &d) in indices[outs.clone()].iter().zip(&dy[outs]) {
            dx[i as usize - base] += d;
        }
    });
    dx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maxima_and_their_gradients_land_where_the_definition_says() {
        let g = PoolGeometry::new([2, 3, 7, 6], 3, 2).unwrap();
        assert_eq!((g.oh, g.ow), (3, 2));
        let x: Vec<f32> = (0..2 * 3 * 7 * 6)
            .map(|i| ((i * 37 % 101) as f32).sin())
            .collect();
        let (y, idx) = forward(&g, &x, true);
        let idx = idx.unwrap();
        let (plain, none) = forward(&g, &x, false);
        assert!(none.is_none() && plain == y);
        // NaNs are passed over alike, and a window of NaNs alone pools to -inf both ways.
        let mut holes = x.clone();
        for i in (0..holes.len())
            .step_by(5)
            .chain([0, 1, 2, 6, 7, 8, 12, 13, 14])
        {
            holes[i] = f32::NAN;
        }
        let ((a, _), (b, _)) = (forward(&g, &holes, true), forward(&g, &holes, false));
        assert!(a.iter().zip(&b).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(a[0], f32::NEG_INFINITY);
        for p in 0..2 * 3 {
            for oy in 0..3 {
                for ox in 0..2 {
                    let mut best = f32::NEG_INFINITY;
                    for ky in 0..3 {
                        for kx in 0..3 {
                            best = best.max(x[p * 42 + (oy * 2 + ky) * 6 + ox * 2 + kx]);
                        }
                    }
                    let o = (p * 3 + oy) * 2 + ox;
                    assert_eq!(y[o], best);
                    assert_eq!(x[idx[o] as usize], best);
                }
            }
        }
        let dy = vec![1.0; y.len()];
        let dx = backward(&g, &idx, &dy);
        assert_eq!(dx.iter().sum::<f32>(), y.len() as f32);
        assert!(PoolGeometry::new([1, 1, 2, 5], 3, 2).is_none());
    }
}
