//! Acting's convolution of a few images: each layer's weights laid out once for the
//! kernel that sums it best at batch 1, the direct kernel's blocks (`direct`) or, for a
//! stride-1 3 x 3 or 5 x 5 layer with enough channels, Winograd's tiles (`winograd`), and the
//! layer's sums, bias and ReLU through whichever it is. The chain (`chain`) and the
//! layer-by-layer path both run through here, so they give the same floats.

use super::conv::Geometry;
use super::direct::{self, pad_channels_last, Packed};
use super::threads::with_scratch;
use super::winograd::{self, Winograd};

/// Images at most that take this path: acting's batches (a drone or a few). Larger batches
/// (training, a probe's share of drones) keep the batch path's gemm.
pub const FEW_IMAGES: usize = 4;

/// A convolution's weights laid out for acting.
pub enum Weights {
    Direct(Packed),
    Winograd(Winograd),
}

impl Weights {
    /// Output channels of a block of sums, padded.
    pub(super) fn width(&self) -> usize {
        self.packed().width()
    }

    /// Blocks of output channels.
    pub(super) fn blocks(&self) -> usize {
        match self {
            Weights::Direct(p) => p.blocks(),
            Weights::Winograd(w) => w.blocks(),
        }
    }

    /// The laid-out floats where they lie (for `heap::back_with_huge_pages`).
    pub(super) fn floats(&self) -> &[f32] {
        self.packed().floats()
    }

    fn packed(&self) -> &Packed {
        match self {
            Weights::Direct(p) => p,
            Weights::Winograd(w) => w.products(),
        }
    }
}

/// The weight ([c_out][c_in][kh][kw]) laid out for the kernel that sums `g`'s layer best.
pub fn pack(g: &Geometry, weight: &[f32]) -> Weights {
    match winograd::tile_for(g) {
        Some(m) => Weights::Winograd(winograd::pack(g, m, weight)),
        None => Weights::Direct(direct::pack(g, weight)),
    }
}

/// The weight laid out for a frame or two: the direct kernel's blocks. Winograd's layout
/// transforms every pair of channels in f64, which costs more than its tiles save in a frame,
/// and e2e's acting meets each step's new weights once.
pub fn pack_once(g: &Geometry, weight: &[f32]) -> Weights {
    Weights::Direct(direct::pack(g, weight))
}

/// Whether weights laid out by [`pack_once`] are worth laying out again by [`pack`].
pub fn worth_repacking(g: &Geometry, w: &Weights) -> bool {
    matches!(w, Weights::Direct(_)) && winograd::tile_for(g).is_some()
}

/// One padded channels-last image's sums (no bias) into `out`, `[blocks][pixels][width]`,
/// each block's then handed with its `sink` to `finish` (`direct::image_sums`' contract,
/// which the Winograd path keeps).
pub(super) fn image_sums<S: Send>(
    g: &Geometry,
    xp: &[f32],
    w: &Weights,
    parts: usize,
    out: &mut [f32],
    sinks: Vec<S>,
    finish: impl Fn(usize, &[f32], S) + Sync,
) {
    match w {
        Weights::Direct(p) => direct::image_sums(g, xp, p, parts, out, sinks, finish),
        Weights::Winograd(wg) => {
            assert_eq!(
                g.stride,
                [1, 1],
                "acting: Winograd's weights for a strided layer"
            );
            winograd::image_sums(g, xp, wg, out, sinks, finish)
        }
    }
}

/// y = conv(x, weight) + bias, [batch, c_out, oh, ow], through a ReLU when `relu`, each
/// image's work cut into at least `parts` shares over the threads (whole blocks of output
/// channels, and runs of pixels when the blocks are fewer).
pub fn forward(
    g: &Geometry,
    x: &[f32],
    w: &Weights,
    bias: &[f32],
    relu: bool,
    parts: usize,
) -> Vec<f32> {
    let n = g.n();
    let (hp, wp) = (g.h + 2 * g.pad[0], g.w + 2 * g.pad[1]);
    let width = w.width();
    let mut y = vec![0.0; g.out_len()];
    with_scratch([hp * wp * g.c_in, n * width * w.blocks()], |[xp, out]| {
        for (i, y) in y.chunks_exact_mut(g.c_out * n).enumerate() {
            pad_channels_last(g, &x[i * g.c_in * g.h * g.w..][..g.c_in * g.h * g.w], xp);
            // Each block lays its own channels' planes of y out.
            let planes = y.chunks_mut(width * n).collect();
            image_sums(g, xp, w, parts, out, planes, |b, out, y| {
                bias_relu(n, out, width, &bias[b * width..], relu, y)
            });
        }
    });
    y
}

/// One block's `out` ([n][width], channels last) plus the bias, through the ReLU when
/// `relu`, into its channels' planes of the image's NCHW `y` ([channels][n], the last
/// block's channels fewer than `width`). Pixel by pixel: `out` is read in order, one line of
/// each plane written at a time.
fn bias_relu(n: usize, out: &[f32], width: usize, bias: &[f32], relu: bool, y: &mut [f32]) {
    let floor = if relu { 0.0 } else { f32::NEG_INFINITY };
    let channels = y.len() / n;
    for (p, px) in out.chunks_exact(width).take(n).enumerate() {
        for (o, (&v, &b)) in px.iter().zip(bias).take(channels).enumerate() {
            y[o * n + p] = (v + b).max(floor);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::conv::tests::data;
    use super::*;
    use crate::simd::{capped, Level};

    /// The batch path's convolution within float rounding, for the network's kinds of layer
    /// and every width of block; the same floats at every SIMD level and however the pixels
    /// are cut over threads.
    #[test]
    fn acting_gives_the_batch_paths_convolution_at_every_level_and_cut() {
        for (x, wshape, s, p) in [
            ([1, 3, 35, 35], [16, 3, 11, 11], [4, 4], [0, 0]),
            ([2, 16, 9, 9], [40, 16, 5, 5], [1, 1], [2, 2]),
            ([1, 8, 6, 7], [96, 8, 3, 3], [1, 1], [1, 1]),
            ([1, 2, 6, 6], [3, 2, 5, 3], [2, 1], [2, 0]),
            ([3, 5, 7, 5], [64, 5, 3, 3], [2, 2], [1, 1]),
            ([1, 6, 13, 13], [48, 6, 3, 3], [1, 1], [1, 1]),
            ([1, 4, 9, 9], [32, 4, 3, 3], [1, 1], [1, 1]),
            ([1, 3, 31, 31], [20, 3, 11, 11], [4, 4], [0, 0]),
            // Winograd's tiles (`winograd`): 3 x 3 and 5 x 5, padded or not, odd sizes that
            // leave tiles part outside, blocks of one, three and four vectors, two images.
            ([1, 64, 13, 13], [64, 64, 3, 3], [1, 1], [1, 1]),
            ([2, 72, 10, 9], [96, 72, 3, 3], [1, 1], [0, 0]),
            ([1, 64, 11, 11], [80, 64, 5, 5], [1, 1], [2, 2]),
            ([1, 96, 14, 13], [128, 96, 5, 5], [1, 1], [1, 2]),
            // Six rows of 14 tiles: two chunks of three (`winograd::chunk_rows`).
            ([1, 64, 11, 27], [64, 64, 5, 5], [1, 1], [2, 2]),
        ] {
            let g = Geometry::new(x, wshape, s, p).unwrap();
            let winograd = x[1] >= 64;
            let (xs, ws, bs) = (
                data(x.iter().product(), 0.1),
                data(wshape.iter().product(), 0.7),
                data(wshape[0], 1.3),
            );
            let packed = pack(&g, &ws);
            assert_eq!(
                matches!(packed, Weights::Winograd(_)),
                winograd,
                "{g:?}: the path the test means"
            );
            for relu in [false, true] {
                let batch = super::super::conv::forward(&g, &xs, &ws, &bs, relu);
                let ours = forward(&g, &xs, &packed, &bs, relu, 1);
                let scale = batch.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
                // Winograd's transforms add a rounding of their own: at most 1.8e-6 of the
                // largest output for F(2x2, 3x3) and 1.9e-5 for F(3x3, 5x5) here (its points
                // reach 2), against about 1e-6 summed directly.
                let tolerance = if winograd { 4e-5 } else { 1e-5 };
                for (a, b) in ours.iter().zip(&batch) {
                    assert!(
                        (a - b).abs() <= tolerance * scale,
                        "{g:?}: {a} vs the batch's {b}"
                    );
                }
                for parts in [2, 3, 7] {
                    assert!(
                        forward(&g, &xs, &packed, &bs, relu, parts) == ours,
                        "{g:?}: {parts} runs of pixels give other floats"
                    );
                }
                for level in Level::ALL {
                    let capped = capped(level, || forward(&g, &xs, &packed, &bs, relu, 2));
                    assert!(capped == ours, "{g:?}: {level:?} gives other floats");
                }
            }
        }
    }
}
