//! A 2-D convolution over NCHW f32 data as im2row + one gemm per chunk of images, and its two
//! gradients (row2im for the input, one gemm per chunk for the weights). Inside a chunk the
//! images are channels-last, so each kernel row over all channels is one contiguous copy: a
//! few thousand runs an image instead of tens of thousands.
//!
//! The batch is cut into chunks by shape alone, and weight gradients are summed chunk by chunk
//! in chunk order, so a result is the same bit for bit whatever the thread count.

use super::gemm::{matmul, Mat};
use super::layout::transpose_each;
use super::threads::{batch_chunks, for_each, per_chunk, with_scratch};

/// Bytes of im2row buffer a chunk aims for: large enough that gemm sees long rows, small
/// enough to stay near the cache (one 227-px AlexNet image already needs 4.4 MB).
const COL_BYTES: usize = 2 << 20;

/// The shape of one convolution: input [batch, c_in, h, w], weight [c_out, c_in, kh, kw].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Geometry {
    pub batch: usize,
    pub c_in: usize,
    pub h: usize,
    pub w: usize,
    pub c_out: usize,
    pub kh: usize,
    pub kw: usize,
    pub stride: [usize; 2],
    pub pad: [usize; 2],
    pub oh: usize,
    pub ow: usize,
}

impl Geometry {
    /// `None` when the weight does not fit the input (or a stride is zero).
    pub fn new(
        x: [usize; 4],
        weight: [usize; 4],
        stride: [usize; 2],
        pad: [usize; 2],
    ) -> Option<Self> {
        let [batch, c_in, h, w] = x;
        let [c_out, wc, kh, kw] = weight;
        let out = |size: usize, k: usize, s: usize, p: usize| {
            (s > 0 && size + 2 * p >= k).then(|| (size + 2 * p - k) / s + 1)
        };
        let oh = out(h, kh, stride[0], pad[0])?;
        let ow = out(w, kw, stride[1], pad[1])?;
        (wc == c_in).then_some(Geometry {
            batch,
            c_in,
            h,
            w,
            c_out,
            kh,
            kw,
            stride,
            pad,
            oh,
            ow,
        })
    }

    /// Columns of the im2row matrix (one per weight of an output channel).
    pub fn k(&self) -> usize {
        self.c_in * self.kh * self.kw
    }

    /// Output pixels of one image.
    pub fn n(&self) -> usize {
        self.oh * self.ow
    }

    pub fn out_len(&self) -> usize {
        self.batch * self.c_out * self.n()
    }

    /// Multiply-adds of the forward pass (and of each gradient).
    fn macs(&self) -> usize {
        self.out_len() * self.k()
    }

    /// The batch as `(first image, images)` chunks, from the shape alone.
    pub(super) fn chunks(&self) -> Vec<(usize, usize)> {
        batch_chunks(self.batch, self.k() * self.n() * 4, COL_BYTES)
    }
}

/// The kernel taps `[lo, hi)` along one axis that land inside `0..size` for an output at
/// `o`, and the input index of tap 0 (which may lie in the padding, hence signed).
fn taps(o: usize, stride: usize, pad: usize, kernel: usize, size: usize) -> (usize, usize, isize) {
    let start = (o * stride) as isize - pad as isize;
    let lo = (-start).clamp(0, kernel as isize) as usize;
    let hi = (size as isize - start).clamp(lo as isize, kernel as isize) as usize;
    (lo, hi, start)
}

/// A chunk's images from NCHW `x` to channels-last [images][h][w][c_in] in `xt`, so that a
/// kernel row over all channels is one contiguous run.
pub(super) fn to_channels_last(g: &Geometry, x: &[f32], b0: usize, images: usize, xt: &mut [f32]) {
    let per = g.c_in * g.h * g.w;
    transpose_each(
        &x[b0 * per..][..images * per],
        images,
        g.c_in,
        g.h * g.w,
        xt,
    );
}

/// The weight [c_out][c_in][kh][kw] in im2row's column order [c_out][kh][kw][c_in].
pub(super) fn weight_channels_last(g: &Geometry, w: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0; w.len()];
    transpose_each(w, g.c_out, g.c_in, g.kh * g.kw, &mut out);
    out
}

/// The inverse of [`weight_channels_last`].
fn weight_from_channels_last(g: &Geometry, wt: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0; wt.len()];
    transpose_each(wt, g.c_out, g.kh * g.kw, g.c_in, &mut out);
    out
}

/// im2row of a channels-last chunk: `col` is [images * n][k], one row per output pixel in
/// (kernel row, kernel column, channel) order, each kernel row one copied run.
fn im2row(g: &Geometry, xt: &[f32], images: usize, col: &mut [f32]) {
    let per_row = g.ow * g.k();
    for i in 0..images {
        let img = &xt[i * g.h * g.w * g.c_in..][..g.h * g.w * g.c_in];
        for oy in 0..g.oh {
            let rows = &mut col[(i * g.oh + oy) * per_row..][..per_row];
            im2row_line(g, img, oy, rows);
        }
    }
}

/// The im2row rows of output row `oy` of one channels-last image into `rows` ([ow][k]).
pub(super) fn im2row_line(g: &Geometry, img: &[f32], oy: usize, rows: &mut [f32]) {
    let (k, c) = (g.k(), g.c_in);
    let run = g.kw * c;
    let (y0, y1, iy0) = taps(oy, g.stride[0], g.pad[0], g.kh, g.h);
    for ox in 0..g.ow {
        let (x0, x1, ix0) = taps(ox, g.stride[1], g.pad[1], g.kw, g.w);
        let row = &mut rows[ox * k..][..k];
        row[..y0 * run].fill(0.0);
        row[y1 * run..].fill(0.0);
        for ki in y0..y1 {
            let dst = &mut row[ki * run..][..run];
            let iy = (iy0 + ki as isize) as usize;
            let from = (iy * g.w) as isize + ix0 + x0 as isize;
            dst[..x0 * c].fill(0.0);
            dst[x1 * c..].fill(0.0);
            dst[x0 * c..x1 * c].copy_from_slice(&img[from as usize * c..][..(x1 - x0) * c]);
        }
    }
}

/// The adjoint of [`im2row`]: adds each entry back onto the channels-last input pixel it came
/// from, in `dxt` (zeroed by the caller).
fn row2im(g: &Geometry, col: &[f32], images: usize, dxt: &mut [f32]) {
    let (k, c) = (g.k(), g.c_in);
    let run = g.kw * c;
    for i in 0..images {
        let img = &mut dxt[i * g.h * g.w * c..][..g.h * g.w * c];
        for oy in 0..g.oh {
            let (y0, y1, iy0) = taps(oy, g.stride[0], g.pad[0], g.kh, g.h);
            for ox in 0..g.ow {
                let (x0, x1, ix0) = taps(ox, g.stride[1], g.pad[1], g.kw, g.w);
                let row = &col[((i * g.oh + oy) * g.ow + ox) * k..][..k];
                for ki in y0..y1 {
                    let src = &row[ki * run + x0 * c..][..(x1 - x0) * c];
                    let iy = (iy0 + ki as isize) as usize;
                    let from = ((iy * g.w) as isize + ix0 + x0 as isize) as usize * c;
                    for (d, s) in img[from..][..src.len()].iter_mut().zip(src) {
                        *d += *s;
                    }
                }
            }
        }
    }
}

/// The adjoint of [`to_channels_last`]: `dxt` back to NCHW in `dx`.
fn from_channels_last(g: &Geometry, dxt: &[f32], images: usize, dx: &mut [f32]) {
    transpose_each(dxt, images, g.h * g.w, g.c_in, dx);
}

/// The output gradient of a chunk regrouped as [c_out][images * n] into `out`, pixels in
/// im2row's row order.
fn gather_grad(g: &Geometry, dy: &[f32], b0: usize, images: usize, out: &mut [f32]) {
    let (n, cn) = (g.n(), images * g.n());
    for i in 0..images {
        for o in 0..g.c_out {
            out[o * cn + i * n..][..n].copy_from_slice(&dy[((b0 + i) * g.c_out + o) * n..][..n]);
        }
    }
}

/// y = conv(x, weight) + bias, [batch, c_out, oh, ow], through a ReLU when `relu`: a batch's
/// path (a few images, as acting asks, take `conv_few`'s).
pub fn forward(g: &Geometry, x: &[f32], weight: &[f32], bias: &[f32], relu: bool) -> Vec<f32> {
    let (k, n, per_x) = (g.k(), g.n(), g.c_in * g.h * g.w);
    let weight = &weight_channels_last(g, weight);
    let mut y = vec![0.0; g.out_len()];
    let work = per_chunk(&mut y, &g.chunks(), g.c_out * n);
    for_each(work, g.macs(), |((b0, images), out)| {
        let cn = images * n;
        with_scratch([images * per_x, k * cn, g.c_out * cn], |[xt, col, prod]| {
            to_channels_last(g, x, b0, images, xt);
            im2row(g, xt, images, col);
            matmul(
                prod,
                Mat::rows(weight, g.c_out, k),
                Mat::rows(col, cn, k).t(),
            );
            bias_relu_into(g, prod, images, bias, relu, out);
        });
    });
    y
}

/// A chunk's product [c_out][images * n] plus the bias, through the ReLU when `relu`, laid
/// into the chunk's NCHW output `out` ([images][c_out][n]).
pub(super) fn bias_relu_into(
    g: &Geometry,
    prod: &[f32],
    images: usize,
    bias: &[f32],
    relu: bool,
    out: &mut [f32],
) {
    let (n, cn) = (g.n(), images * g.n());
    let floor = if relu { 0.0 } else { f32::NEG_INFINITY };
    for i in 0..images {
        for o in 0..g.c_out {
            let src = &prod[o * cn + i * n..][..n];
            let dst = &mut out[(i * g.c_out + o) * n..][..n];
            for (d, s) in dst.iter_mut().zip(src) {
                *d = (s + bias[o]).max(floor);
            }
        }
    }
}

/// The input's gradient, [batch, c_in, h, w], from the output's `dy`.
pub fn backward_x(g: &Geometry, weight: &[f32], dy: &[f32]) -> Vec<f32> {
    let (k, n) = (g.k(), g.n());
    let per_image = g.c_in * g.h * g.w;
    let weight = &weight_channels_last(g, weight);
    let mut dx = vec![0.0; g.batch * per_image];
    let work = per_chunk(&mut dx, &g.chunks(), per_image);
    for_each(work, g.macs(), |((b0, images), dx)| {
        let cn = images * n;
        with_scratch(
            [g.c_out * cn, k * cn, images * per_image],
            |[grad, dcol, dxt]| {
                gather_grad(g, dy, b0, images, grad);
                matmul(
                    dcol,
                    Mat::rows(grad, g.c_out, cn).t(),
                    Mat::rows(weight, g.c_out, k),
                );
                dxt.fill(0.0);
                row2im(g, dcol, images, dxt);
                from_channels_last(g, dxt, images, dx);
            },
        );
    });
    dx
}

/// The weight's gradient [c_out, c_in, kh, kw] and the bias's [c_out], from input `x` and the
/// output's `dy`.
pub fn backward_weight(g: &Geometry, x: &[f32], dy: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let (k, n) = (g.k(), g.n());
    let chunks = g.chunks();
    let part = g.c_out * (k + 1);
    let mut partials = vec![0.0; chunks.len() * part];
    let work: Vec<_> = chunks.into_iter().zip(partials.chunks_mut(part)).collect();
    let per_x = g.c_in * g.h * g.w;
    for_each(work, g.macs(), |((b0, images), out)| {
        let cn = images * n;
        with_scratch([images * per_x, k * cn, g.c_out * cn], |[xt, col, grad]| {
            to_channels_last(g, x, b0, images, xt);
            im2row(g, xt, images, col);
            gather_grad(g, dy, b0, images, grad);
            let (dw, db) = out.split_at_mut(g.c_out * k);
            matmul(dw, Mat::rows(grad, g.c_out, cn), Mat::rows(col, cn, k));
            for (o, d) in db.iter_mut().enumerate() {
                *d = grad[o * cn..][..cn].iter().sum();
            }
        });
    });
    let mut total = vec![0.0; part];
    for p in partials.chunks(part) {
        for (t, v) in total.iter_mut().zip(p) {
            *t += v;
        }
    }
    let db = total.split_off(g.c_out * k);
    (weight_from_channels_last(g, &total), db)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// The definition, one output at a time.
    fn naive(g: &Geometry, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        let mut y = vec![0.0; g.out_len()];
        for bi in 0..g.batch {
            for o in 0..g.c_out {
                for oy in 0..g.oh {
                    for ox in 0..g.ow {
                        let mut s = b[o];
                        for c in 0..g.c_in {
                            for ki in 0..g.kh {
                                for kj in 0..g.kw {
                                    let iy = (oy * g.stride[0] + ki) as isize - g.pad[0] as isize;
                                    let ix = (ox * g.stride[1] + kj) as isize - g.pad[1] as isize;
                                    if iy < 0 || ix < 0 || iy >= g.h as isize || ix >= g.w as isize
                                    {
                                        continue;
                                    }
                                    let xi =
                                        ((bi * g.c_in + c) * g.h + iy as usize) * g.w + ix as usize;
                                    s += x[xi] * w[((o * g.c_in + c) * g.kh + ki) * g.kw + kj];
                                }
                            }
                        }
                        y[((bi * g.c_out + o) * g.oh + oy) * g.ow + ox] = s;
                    }
                }
            }
        }
        y
    }

    /// Smooth test values, different per `seed`.
    pub(crate) fn data(n: usize, seed: f32) -> Vec<f32> {
        (0..n).map(|i| (i as f32 * 0.37 + seed).sin()).collect()
    }

    #[test]
    fn forward_and_adjoints_agree_with_the_definition() {
        for (x, w, s, p) in [
            ([3, 3, 17, 15], [5, 3, 8, 8], [4, 4], [0, 0]),
            ([2, 4, 9, 7], [6, 4, 3, 3], [1, 1], [1, 1]),
            ([11, 2, 6, 6], [3, 2, 5, 3], [2, 1], [2, 0]),
            ([1, 1, 4, 4], [1, 1, 4, 4], [3, 3], [3, 3]),
        ] {
            let g = Geometry::new(x, w, s, p).unwrap();
            let (xs, ws, bs) = (
                data(x.iter().product(), 0.1),
                data(w.iter().product(), 0.7),
                data(w[0], 1.3),
            );
            let y = forward(&g, &xs, &ws, &bs, false);
            let r = forward(&g, &xs, &ws, &bs, true);
            assert!(r.iter().zip(&y).all(|(r, y)| *r == y.max(0.0)));
            let want = naive(&g, &xs, &ws, &bs);
            for (a, b) in y.iter().zip(&want) {
                assert!((a - b).abs() < 1e-4, "{g:?}: {a} vs {b}");
            }
            // Adjoint identities: <dy, conv(dx)> = <backward_x(dy), dx>, likewise for weights.
            let dy = data(g.out_len(), 2.9);
            let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>();
            let zero_b = vec![0.0; w[0]];
            let lhs = dot(&dy, &forward(&g, &xs, &ws, &zero_b, false));
            let rhs = dot(&backward_x(&g, &ws, &dy), &xs);
            assert!((lhs - rhs).abs() < 1e-3 * lhs.abs().max(1.0), "{g:?}: dx");
            let (dw, db) = backward_weight(&g, &xs, &dy);
            assert!(
                (lhs - dot(&dw, &ws)).abs() < 1e-3 * lhs.abs().max(1.0),
                "{g:?}: dw"
            );
            for o in 0..w[0] {
                let sum: f32 = (0..g.batch)
                    .map(|b| dy[(b * w[0] + o) * g.n()..][..g.n()].iter().sum::<f32>())
                    .sum();
                assert!((db[o] - sum).abs() < 1e-3, "{g:?}: db");
            }
        }
    }

    #[test]
    fn a_kernel_larger_than_the_padded_input_is_refused() {
        assert!(Geometry::new([1, 3, 4, 4], [2, 3, 7, 7], [1, 1], [1, 1]).is_none());
        assert!(Geometry::new([1, 3, 4, 4], [2, 2, 3, 3], [1, 1], [0, 0]).is_none());
        assert!(Geometry::new([1, 3, 4, 4], [2, 3, 3, 3], [0, 1], [0, 0]).is_none());
    }
}
