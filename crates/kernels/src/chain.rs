//! Acting's convolutions as one chain on channels-last data: each convolution's sums
//! (`direct`) go through the bias, the ReLU and, where the network pools, the max-pool in
//! the block's own epilogue, on the thread that summed the block, sixteen channels to a
//! vector, and its output is laid out as the next convolution's zero-padded channels-last
//! input. Layer by layer, each output was turned into NCHW planes (a scatter over as many
//! planes as channels), pooled plane by plane in scalar code on one core, and turned back
//! into channels last for the next layer: passes over every output that the epilogue saves,
//! taking each block while it is still in the cache, on the thread that summed it.
//!
//! The floats are those of the layer-by-layer path (`acting::forward`, then `pool`), bit for
//! bit (tested): the window's maximum is taken before the bias and the ReLU, which is exact,
//! as rounding `a + b` is monotone in `a`.

use super::acting::{image_sums, Weights};
use super::conv::Geometry;
use super::direct::pad_channels_last;
use super::layout::transpose_each;
use super::pool::PoolGeometry;
use super::threads::with_scratch;

/// One convolution of the chain, for one image: its shape, its weights in the acting
/// kernel's blocks, its bias, whether a ReLU follows and the max-pool after it, if any.
#[derive(Clone, Copy)]
pub struct Stage<'a> {
    pub g: Geometry,
    pub w: &'a Weights,
    pub bias: &'a [f32],
    pub relu: bool,
    pub pool: Option<PoolGeometry>,
}

impl Stage<'_> {
    /// The stage's output: (channels, height, width).
    fn out_dims(&self) -> [usize; 3] {
        match &self.pool {
            Some(p) => [self.g.c_out, p.oh, p.ow],
            None => [self.g.c_out, self.g.oh, self.g.ow],
        }
    }
}

/// Whether each stage reads what the one before it writes, every one for a single image
/// (its pool pooling its own output).
pub fn fits(stages: &[Stage]) -> bool {
    let pools = stages.iter().all(|s| {
        s.g.batch == 1
            && s.pool
                .as_ref()
                .is_none_or(|p| [p.batch, p.channels, p.h, p.w] == [1, s.g.c_out, s.g.oh, s.g.ow])
    });
    let links = stages
        .windows(2)
        .all(|w| w[0].out_dims() == [w[1].g.c_in, w[1].g.h, w[1].g.w]);
    !stages.is_empty() && pools && links
}

/// The last stage's output, [channels][height][width], of one image `x`
/// ([c_in][h][w] as the first stage reads it), its work cut into at least `parts` shares;
/// `after` is called once each stage's convolution (with its epilogue) is done and, for a
/// stage that pools, once more when its output is laid out for the next.
pub fn forward(stages: &[Stage], x: &[f32], parts: usize, after: &mut dyn FnMut()) -> Vec<f32> {
    assert!(fits(stages), "chain: stages that do not link up");
    let first = &stages[0].g;
    let [hp, wp] = padded(first);
    let mut xp = vec![0.0; hp * wp * first.c_in];
    pad_channels_last(first, x, &mut xp);
    for (i, s) in stages.iter().enumerate() {
        let [_, oh, ow] = s.out_dims();
        let width = s.w.width();
        let per_block = oh * ow * width;
        let next = with_scratch(
            [s.g.n() * width * s.w.blocks(), per_block * s.w.blocks()],
            |[out, post]| {
                let sinks = post.chunks_exact_mut(per_block).collect();
                image_sums(&s.g, &xp, s.w, parts, out, sinks, |b, out, post| {
                    epilogue(s, &s.bias[b * width..], out, width, post)
                });
                after();
                match stages.get(i + 1) {
                    Some(n) => to_padded(&n.g, post, width),
                    None => to_planes(s.g.c_out, oh * ow, post, width),
                }
            },
        );
        if s.pool.is_some() {
            after();
        }
        xp = next;
    }
    xp
}

fn padded(g: &Geometry) -> [usize; 2] {
    [g.h + 2 * g.pad[0], g.w + 2 * g.pad[1]]
}

/// One block's sums `out` ([pixels][width]) plus `bias` (from its first channel on),
/// through the ReLU and the pool, into `post` ([out pixels][width]). The last block's
/// channels past the bias are padding, left as they are: nothing reads them.
fn epilogue(s: &Stage, bias: &[f32], out: &[f32], width: usize, post: &mut [f32]) {
    let floor = if s.relu { 0.0 } else { f32::NEG_INFINITY };
    let Some(p) = &s.pool else {
        for (dst, src) in post.chunks_exact_mut(width).zip(out.chunks_exact(width)) {
            for ((d, &v), &b) in dst.iter_mut().zip(src).zip(bias) {
                *d = (v + b).max(floor);
            }
        }
        return;
    };
    for (o, dst) in post.chunks_exact_mut(width).enumerate() {
        let (oy, ox) = (o / p.ow, o % p.ow);
        dst.fill(f32::NEG_INFINITY);
        for ky in 0..p.kernel {
            let row = (oy * p.stride + ky) * p.w + ox * p.stride;
            for src in out[row * width..][..p.kernel * width].chunks_exact(width) {
                // `max` passes a NaN over, as the pool's own loop does.
                for (d, &v) in dst.iter_mut().zip(src) {
                    *d = d.max(v);
                }
            }
        }
        for (d, &b) in dst.iter_mut().zip(bias) {
            *d = (*d + b).max(floor);
        }
    }
}

/// The blocks' outputs (`post`, [blocks][pixels][width]) as `next`'s zero-padded
/// channels-last input.
fn to_padded(next: &Geometry, post: &[f32], width: usize) -> Vec<f32> {
    let [hp, wp] = padded(next);
    let (c, [ph, pw]) = (next.c_in, next.pad);
    let pixels = next.h * next.w;
    let mut xp = vec![0.0; hp * wp * c];
    for (b, block) in post.chunks_exact(pixels * width).enumerate() {
        let take = width.min(c - b * width);
        for (p, src) in block.chunks_exact(width).enumerate() {
            let (y, x) = (p / next.w, p % next.w);
            let at = ((y + ph) * wp + x + pw) * c + b * width;
            xp[at..][..take].copy_from_slice(&src[..take]);
        }
    }
    xp
}

/// The blocks' outputs as `channels` planes of `pixels`: each block transposed into its
/// channels' planes, the last block's padding planes (last of all) cut off.
fn to_planes(channels: usize, pixels: usize, post: &[f32], width: usize) -> Vec<f32> {
    let mut y = vec![0.0; post.len()];
    transpose_each(post, post.len() / (pixels * width), pixels, width, &mut y);
    y.truncate(channels * pixels);
    y
}

/// The layer-by-layer path's floats, which the tests hold the chain to.
#[cfg(test)]
fn by_layers(stages: &[Stage], x: &[f32]) -> Vec<f32> {
    let mut x = x.to_vec();
    for s in stages {
        x = super::acting::forward(&s.g, &x, s.w, s.bias, s.relu, 1);
        if let Some(p) = &s.pool {
            x = super::pool::forward(p, &x, false).0;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::super::acting::pack;
    use super::super::conv::tests::data;
    use super::*;

    /// A small network's kinds of stage: a strided first layer on three channels, padded
    /// layers, pools after some, blocks of every width (the last padded), with and without
    /// the ReLU.
    #[test]
    fn the_chain_gives_the_layer_by_layer_floats() {
        // (c_out, kernel, stride, pad, pooled, relu)
        let layers = [
            (20, 5, 2, 0, true, true),
            (40, 3, 1, 1, false, true),
            (64, 3, 1, 1, true, false),
            (16, 3, 1, 1, false, true),
        ];
        let (mut c, mut hw) = (3, 29);
        let mut geoms = vec![];
        for &(c_out, k, s, p, pooled, relu) in &layers {
            let g = Geometry::new([1, c, hw, hw], [c_out, c, k, k], [s, s], [p, p]).unwrap();
            let pool = pooled.then(|| PoolGeometry::new([1, c_out, g.oh, g.ow], 3, 2).unwrap());
            hw = pool.map_or(g.oh, |p| p.oh);
            c = c_out;
            let w = data(c_out * g.k(), 0.3 + c as f32 * 0.01);
            geoms.push((g, pack(&g, &w), data(c_out, 1.7), relu, pool));
        }
        let stages: Vec<Stage> = geoms
            .iter()
            .map(|(g, w, bias, relu, pool)| Stage {
                g: *g,
                w,
                bias,
                relu: *relu,
                pool: *pool,
            })
            .collect();
        assert!(fits(&stages));
        let skipped = [stages[0], stages[2]];
        assert!(!fits(&skipped), "20 channels read as 40");
        let x = data(3 * 29 * 29, 0.9);
        let want = by_layers(&stages, &x);
        for parts in [1, 2, 5] {
            let mut marks = 0;
            let got = forward(&stages, &x, parts, &mut || marks += 1);
            assert_eq!(got.len(), want.len());
            assert!(
                got == want,
                "{parts} parts: other floats than layer by layer"
            );
            assert_eq!(marks, layers.len() + 2, "a mark per stage and per pool");
        }
    }
}
