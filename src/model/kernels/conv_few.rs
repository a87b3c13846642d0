//! A convolution's forward pass for a few images (acting: one frame per drone), where the
//! batch path cuts its work by image and leaves one image on one core.
//!
//! The same arithmetic as the batch path (its chunks of images, channels-last im2row, one gemm
//! against the weight in im2row's column order), with every stage shared by the cores: the
//! weight's layout pass and the product by blocks of output channels, im2row by output rows.
//! A product is cut only where gemm keeps the whole product's sums (see [`MIN_BLOCK`]), so
//! the floats are the batch path's bit for bit whatever the thread count (tested).

use super::conv::{bias_relu_into, im2row_line, to_channels_last, Geometry};
use super::gemm::{matmul, Mat};
use super::layout::transpose_each;
use super::threads::{for_each, per_chunk, threads, with_scratch};

/// Images at most that take this path: acting's batches (a drone or a few). Larger batches
/// (training, a probe's share of drones) keep the batch path; the floats are the same.
pub const FEW_IMAGES: usize = 4;

/// y = conv(x, weight) + bias, [batch, c_out, oh, ow], through a ReLU when `relu`.
pub fn forward(g: &Geometry, x: &[f32], weight: &[f32], bias: &[f32], relu: bool) -> Vec<f32> {
    forward_laid_out(g, x, &im2row_weight(g, weight), bias, relu)
}

/// [`forward`] with the weight already in im2row's order ([`im2row_weight`]): acting meets
/// the same weights frame after frame, and at 64 px laying them out was a seventh of a
/// forward pass.
pub fn forward_laid_out(g: &Geometry, x: &[f32], wt: &[f32], bias: &[f32], relu: bool) -> Vec<f32> {
    forward_in(g, x, wt, bias, relu, threads())
}

/// The weight [c_out][c_in][kh][kw] in im2row's order [c_out][kh][kw][c_in], by blocks of
/// output channels on the cores.
pub fn im2row_weight(g: &Geometry, weight: &[f32]) -> Vec<f32> {
    let k = g.k();
    let mut wt = vec![0.0; weight.len()];
    let layout = channel_parts(g.c_out, usize::MAX, threads());
    let work = per_chunk(&mut wt, &layout, k);
    for_each(work, weight.len(), |((o0, rows), t)| {
        transpose_each(&weight[o0 * k..][..rows * k], rows, g.c_in, g.kh * g.kw, t)
    });
    wt
}

/// Fewest output channels a product block takes, and fewest columns (pixels of the images a
/// gemm spans) at which the product is cut at all: gemm sums a product with a row or a few,
/// or a narrow one, along k another way than a wide one, and these keep every cut product on
/// the path the whole one takes (tested on the network's shapes).
const MIN_BLOCK: usize = 16;
const MIN_COLUMNS: usize = 64;

/// The output channels cut into up to `blocks` parts of at least [`MIN_BLOCK`] (one part when
/// there are fewer, or when the product has fewer than [`MIN_COLUMNS`] columns), as even as
/// the rows allow: `(first channel, channels)`.
fn channel_parts(c_out: usize, columns: usize, blocks: usize) -> Vec<(usize, usize)> {
    let parts = if columns < MIN_COLUMNS {
        1
    } else {
        blocks.min(c_out / MIN_BLOCK).max(1)
    };
    (0..parts)
        .map(|i| {
            let (a, b) = (c_out * i / parts, c_out * (i + 1) / parts);
            (a, b - a)
        })
        .collect()
}

/// [`forward_laid_out`] with each product cut into up to `blocks` parts. One part per thread:
/// gemm packs the im2row matrix again for every part, so more parts than threads cost packing
/// and save nothing.
fn forward_in(
    g: &Geometry,
    x: &[f32],
    wt: &[f32],
    bias: &[f32],
    relu: bool,
    blocks: usize,
) -> Vec<f32> {
    let (k, n, per_x) = (g.k(), g.n(), g.c_in * g.h * g.w);
    let mut y = vec![0.0; g.out_len()];
    let chunks = g.chunks();
    let widest = chunks.iter().map(|c| c.1).max().unwrap_or(0);
    let cols = widest * n;
    with_scratch(
        [widest * per_x, k * cols, g.c_out * cols],
        |[xt, col, prod]| {
            // The batch path's chunks of images, so each product has the batch path's shape.
            for ((b0, images), out) in per_chunk(&mut y, &chunks, g.c_out * n) {
                let cn = images * n;
                to_channels_last(g, x, b0, images, xt);
                let xt: &[f32] = xt;
                let lines: Vec<_> = col[..k * cn].chunks_mut(g.ow * k).enumerate().collect();
                // Copied one run at a time, an element costs about what a vector of gemm's
                // multiply-adds does.
                for_each(lines, 16 * k * cn, |(line, rows)| {
                    let (i, oy) = (line / g.oh, line % g.oh);
                    im2row_line(g, &xt[i * per_x..][..per_x], oy, rows)
                });
                let col: &[f32] = col;
                let parts = channel_parts(g.c_out, cn, blocks);
                let products = per_chunk(&mut prod[..g.c_out * cn], &parts, cn);
                for_each(products, g.c_out * k * cn, |((o0, rows), dst)| {
                    matmul(
                        dst,
                        Mat::rows(&wt[o0 * k..], rows, k),
                        Mat::rows(&col[..k * cn], cn, k).t(),
                    );
                });
                bias_relu_into(g, prod, images, bias, relu, out);
            }
        },
    );
    y
}

#[cfg(test)]
mod tests {
    use super::super::conv::tests::data;
    use super::*;

    /// The batch path's floats, for the network's kinds of layer (conv1's stride 4 and 3
    /// channels, padded 5x5 and 3x3) and edge cases of the padding, however the output
    /// channels are cut (so whatever the thread count).
    #[test]
    fn a_few_images_give_the_batch_paths_floats() {
        for (x, w, s, p) in [
            ([1, 3, 35, 35], [16, 3, 11, 11], [4, 4], [0, 0]),
            ([2, 16, 9, 9], [40, 16, 5, 5], [1, 1], [2, 2]),
            ([3, 8, 6, 7], [20, 8, 3, 3], [1, 1], [1, 1]),
            ([1, 2, 6, 6], [3, 2, 5, 3], [2, 1], [2, 0]),
            ([1, 1, 4, 4], [1, 1, 4, 4], [3, 3], [3, 3]),
            ([4, 5, 7, 5], [130, 5, 3, 3], [2, 2], [1, 1]),
            ([1, 8, 3, 3], [48, 8, 3, 3], [1, 1], [1, 1]),
            ([2, 9, 13, 13], [70, 9, 3, 3], [1, 1], [1, 1]),
        ] {
            let g = Geometry::new(x, w, s, p).unwrap();
            let (xs, ws, bs) = (
                data(x.iter().product(), 0.1),
                data(w.iter().product(), 0.7),
                data(w[0], 1.3),
            );
            for relu in [false, true] {
                let batch = super::super::conv::forward(&g, &xs, &ws, &bs, relu);
                let wt = im2row_weight(&g, &ws);
                for blocks in [1, 2, 3, 7] {
                    assert!(
                        forward_in(&g, &xs, &wt, &bs, relu, blocks) == batch,
                        "{g:?}: {blocks} blocks of output channels give other floats"
                    );
                }
            }
        }
    }
}
