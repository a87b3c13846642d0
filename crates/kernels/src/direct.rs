//! A convolution for a few images (acting) as an implicit gemm: each output pixel's
//! receptive field is read where it lies in a zero-padded channels-last copy of the image,
//! never copied into an im2row matrix, against weights laid out once into the kernel's own
//! blocks (kept by `laid_out`, so a frame packs nothing). A tile of six pixels times a block
//! of 64 output channels stays in AVX-512 registers along a span of k whose weights stay in
//! the L1 cache across all the pixels; each thread takes whole blocks of channels where there
//! are enough (its share of the weights only) and lays its own channels' planes out.
//!
//! At batch 1 the im2row path copied conv1's 3,025 x 363 matrix and gemm packed it again,
//! more memory traffic than the multiply-adds' time, and the gemm packed every weight anew
//! for each frame.
//!
//! Every output is one fused multiply-add chain along k, in im2row's order (kernel row,
//! kernel column, channel), at every vector width and whatever the cut of the work over
//! threads: the floats depend on neither the SIMD level nor the thread count (tested). They
//! differ from the batch path's gemm, which sums k in blocks, within float rounding (tested).

// The AVX2 and AVX-512 tiles (intrinsics, prefetches) run behind `simd::level`'s check.
#![allow(unsafe_code)]

use super::conv::{weight_channels_last, Geometry};
use super::threads::{for_each, per_chunk};
#[cfg(target_arch = "x86_64")]
use crate::simd::Level;

/// Lanes of a vector: one AVX-512 register of f32 (two AVX2 ones).
const LANES: usize = 16;
type Lane = [f32; LANES];

/// A convolution's weights in the kernel's blocks: for each block of `vectors` x 16 output
/// channels, `[k][vectors]` lanes (channels past c_out are zero).
pub struct Packed {
    vectors: usize,
    blocks: usize,
    k: usize,
    c_out: usize,
    lanes: Vec<Lane>,
}

impl Packed {
    /// Output channels of a block, padded.
    pub(super) fn width(&self) -> usize {
        self.vectors * LANES
    }

    /// Blocks of output channels.
    pub(super) fn blocks(&self) -> usize {
        self.blocks
    }

    /// The weights' floats where they lie.
    pub(super) fn floats(&self) -> &[f32] {
        self.lanes.as_flattened()
    }
}

/// Laid-out weights from which on the kernel fetches each span's successor ahead: below it
/// they stay in L2 from one frame to the next, and the fetches only cost (the 64-px preset's
/// convolutions ran slower with them).
const FETCH_AHEAD_BYTES: usize = 1 << 20;

/// Pixels of the widest tile: runs of pixels are cut at its multiples.
const TILE_PIXELS: usize = 24;

/// Vectors a block of output channels takes: the widest of 4, 3, 2, 1 that divides the
/// channels' vectors (so no block is padded but the last when none does). Four vectors by
/// six pixels fill AVX-512's registers; six by four, measured on the network's layers, ran
/// slower (more weights per step, read from the cache).
fn vectors_for(c_out: usize) -> usize {
    let v = c_out.div_ceil(LANES).max(1);
    [4, 3, 2]
        .into_iter()
        .find(|&c| v.is_multiple_of(c))
        .unwrap_or(1)
}

/// The weight ([c_out][c_in][kh][kw]) in the kernel's blocks, k in im2row's order (kernel
/// row, kernel column, channel), block by block on the cores.
pub fn pack(g: &Geometry, weight: &[f32]) -> Packed {
    let (k, vectors) = (g.k(), vectors_for(g.c_out));
    assert_eq!(
        weight.len(),
        g.c_out * k,
        "direct::pack: weight of another shape"
    );
    let wt = weight_channels_last(g, weight);
    let width = vectors * LANES;
    let blocks = g.c_out.div_ceil(width);
    let mut lanes = vec![[0.0; LANES]; blocks * k * vectors];
    let work: Vec<_> = lanes.chunks_mut(k * vectors).enumerate().collect();
    for_each(work, weight.len(), |(b, lanes)| {
        for (j, row) in wt.chunks_exact(k).skip(b * width).take(width).enumerate() {
            for (kk, &v) in row.iter().enumerate() {
                lanes[kk * vectors + j / LANES][j % LANES] = v;
            }
        }
    });
    Packed {
        vectors,
        blocks,
        k,
        c_out: g.c_out,
        lanes,
    }
}

/// `products` 1 x 1 convolutions' weights (`weights`, [products][c_out][c_in]) as one set
/// of blocks, each block of output channels of every product side by side: block `b` of
/// product `i` is block `b * products + i`. A Winograd layer's block runs product after
/// product, so the weights each one reads next follow the ones it reads now, and the
/// kernel's fetch ahead (`blocks`) covers them.
pub(super) fn pack_products(g: &Geometry, weights: &[f32], products: usize) -> Packed {
    assert!(
        g.kh == 1 && g.kw == 1,
        "direct: products are 1 x 1 convolutions"
    );
    let each: Vec<Packed> = weights
        .chunks_exact(weights.len() / products)
        .map(|w| pack(g, w))
        .collect();
    let (k, vectors, blocks) = (g.k(), each[0].vectors, each[0].blocks);
    let per_block = k * vectors;
    let mut lanes = Vec::with_capacity(per_block * blocks * products);
    for b in 0..blocks {
        for p in &each {
            lanes.extend_from_slice(&p.lanes[b * per_block..][..per_block]);
        }
    }
    Packed {
        vectors,
        blocks: blocks * products,
        k,
        c_out: g.c_out,
        lanes,
    }
}

/// One padded image's sums (no bias) into `out`, `[blocks][pixels][width]`, each block's
/// then handed with its `sink` to `finish`: on the thread that summed it where whole blocks
/// go to the threads (each reads only its blocks' weights), else once every run of pixels
/// is done (where the blocks are fewer than `parts`).
pub fn image_sums<S: Send>(
    g: &Geometry,
    xp: &[f32],
    w: &Packed,
    parts: usize,
    out: &mut [f32],
    sinks: Vec<S>,
    finish: impl Fn(usize, &[f32], S) + Sync,
) {
    assert!(
        w.k == g.k() && w.c_out == g.c_out && sinks.len() == w.blocks,
        "direct: weights laid out for another shape"
    );
    let (n, width) = (g.n(), w.width());
    let cost = g.c_out * g.k() * n;
    let job = |b, p0, count| Job {
        g,
        xp,
        w,
        b,
        p0,
        count,
    };
    let runs = pixel_runs(n, TILE_PIXELS, parts.div_ceil(w.blocks));
    let blocks = out.chunks_exact_mut(n * width).zip(sinks).enumerate();
    if runs.len() == 1 {
        for_each(blocks.collect(), cost, |(b, (out, sink))| {
            run(&job(b, 0, n), out);
            finish(b, out, sink);
        });
        return;
    }
    let (mut sinks, mut work) = (Vec::with_capacity(w.blocks), vec![]);
    for (b, (out, sink)) in blocks {
        sinks.push(sink);
        work.extend(
            per_chunk(out, &runs, width)
                .into_iter()
                .map(|(run, out)| ((b, run), out)),
        );
    }
    for_each(work, cost, |((b, (p0, count)), out)| {
        run(&job(b, p0, count), out)
    });
    let done: Vec<_> = out.chunks_exact(n * width).zip(sinks).enumerate().collect();
    for_each(done, n * width * w.blocks, |(b, (out, sink))| {
        finish(b, out, sink)
    });
}

/// Pixels `p0 .. p0 + count` of block `b` of a 1 x 1 convolution `g` over `xp`
/// ([pixels][c_in]) into `out` ([count][width]): a Winograd product.
pub(super) fn product(
    g: &Geometry,
    xp: &[f32],
    w: &Packed,
    b: usize,
    p0: usize,
    count: usize,
    out: &mut [f32],
) {
    debug_assert!(g.kh == 1 && g.kw == 1);
    run(
        &Job {
            g,
            xp,
            w,
            b,
            p0,
            count,
        },
        out,
    );
}

/// One image's input, [c_in][h][w], as [h + 2 pad][w + 2 pad][c_in] with zeros around.
pub(super) fn pad_channels_last(g: &Geometry, x: &[f32], xp: &mut [f32]) {
    let (c, [ph, pw]) = (g.c_in, g.pad);
    let wp = g.w + 2 * pw;
    let plane = g.h * g.w;
    xp.fill(0.0);
    for yy in 0..g.h {
        let row = &mut xp[((yy + ph) * wp + pw) * c..][..g.w * c];
        let at = yy * g.w;
        if c == 3 {
            // A frame's three channels pixel by pixel: a strided write per value, channel by
            // channel, was a large share of a 64-px frame's forward, whose layers are small.
            let [r, gr, b] = [0, 1, 2].map(|ci| &x[ci * plane + at..][..g.w]);
            for (((px, &r), &gv), &bv) in row.chunks_exact_mut(3).zip(r).zip(gr).zip(b) {
                px.copy_from_slice(&[r, gv, bv]);
            }
            continue;
        }
        for (ci, line) in x.chunks_exact(plane).map(|p| &p[at..][..g.w]).enumerate() {
            for (dst, &v) in row.iter_mut().skip(ci).step_by(c).zip(line) {
                *dst = v;
            }
        }
    }
}

/// `pixels` cut into up to `parts` runs of whole tiles, as even as the tiles allow:
/// `(first pixel, pixels)`. A function of the shape and `parts` alone.
fn pixel_runs(pixels: usize, tile: usize, parts: usize) -> Vec<(usize, usize)> {
    let tiles = pixels.div_ceil(tile);
    let parts = parts.clamp(1, tiles.max(1));
    (0..parts)
        .map(|i| {
            let (a, b) = (
                tiles * i / parts * tile,
                (tiles * (i + 1) / parts * tile).min(pixels),
            );
            (a, b - a)
        })
        .collect()
}

/// Pixels `p0 .. p0 + count` of block `b` of a padded image `xp`.
#[derive(Clone, Copy)]
struct Job<'a> {
    g: &'a Geometry,
    xp: &'a [f32],
    w: &'a Packed,
    b: usize,
    p0: usize,
    count: usize,
}

/// The job's sums into `out` ([count][width]), at the widest level the CPU has.
fn run(job: &Job, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        let level = crate::simd::level();
        if level >= Level::Avx512 {
            // SAFETY: `simd::level` is never above what the CPU has: here AVX-512F and FMA.
            #[allow(unsafe_code)]
            return unsafe { avx512::run(job, out) };
        }
        if level >= Level::Avx2 {
            // SAFETY: `simd::level` is never above what the CPU has: here AVX2 and FMA.
            #[allow(unsafe_code)]
            return unsafe { run_avx2(job, out) };
        }
    }
    run_with(job, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn run_avx2(job: &Job, out: &mut [f32]) {
    run_with(job, out)
}

/// Tiles of portable code, which the compiler vectorises for the level it is built under:
/// with AVX2's 16 registers of half a lane, six accumulators.
#[inline(always)]
fn run_with(job: &Job, out: &mut [f32]) {
    match job.w.vectors {
        4 => blocks(job, out, tile::<4, 1>, tile::<4, 1>),
        3 => blocks(job, out, tile::<3, 2>, tile::<3, 1>),
        2 => blocks(job, out, tile::<2, 3>, tile::<2, 1>),
        _ => blocks(job, out, tile::<1, 6>, tile::<1, 1>),
    }
}

/// A tile's sums: `P` receptive fields at `bases` times one block's weights, with a
/// cache line from `ahead` on fetched each step (where it is not null).
type Tile<const V: usize, const P: usize> =
    fn(&[f32], [usize; P], Span, &[Lane], *const Lane, &mut [[Lane; V]; P]);

/// The job into `out` ([count][width]): span by span of k (its weights stay in the L1
/// cache across the pixels), tile by tile (`full`); the last pixels, fewer than a tile, one
/// at a time (`one`).
#[inline(always)]
fn blocks<const V: usize, const P: usize>(
    job: &Job,
    out: &mut [f32],
    full: Tile<V, P>,
    one: Tile<V, 1>,
) {
    let Job {
        g,
        xp,
        w,
        b,
        p0,
        count,
    } = *job;
    let (k, width) = (w.k, V * LANES);
    let wp = g.w + 2 * g.pad[1];
    // Where pixel p's receptive field starts in the padded image.
    let base = |p: usize| {
        let (oy, ox) = (p / g.ow, p % g.ow);
        (oy * g.stride[0] * wp + ox * g.stride[1]) * g.c_in
    };
    let (run, row) = (g.kw * g.c_in, wp * g.c_in);
    let spans = spans(g.kh, run, row, chunk_len::<V>());
    out.fill(0.0);
    let wb = &w.lanes[b * k * V..][..k * V];
    {
        for &(first, span) in &spans {
            let ws = &wb[first * V..][..span.steps() * V];
            let at = |p: usize| base(p0 + p) + first / run * row + first % run;
            let whole = count - count % P;
            // The span's first V tiles fetch the weights that follow it in memory (the next
            // span, or the next block a Winograd layer runs), a line a step, so they are in
            // the cache when its pass begins: the hardware's prefetcher starts each one
            // afresh, and a layer whose weights come from memory waited on every first tile.
            // Weights that stay in the cache between frames (the 64-px preset's) skip it.
            let next = ws.as_ptr_range().end;
            let fetch = std::mem::size_of_val(w.lanes.as_slice()) >= FETCH_AHEAD_BYTES;
            for t in (0..whole).step_by(P) {
                let mut acc = [[[0.0; LANES]; V]; P];
                for (i, a) in acc.iter_mut().enumerate() {
                    load(a, &out[(t + i) * width..][..width]);
                }
                let ahead = match fetch && t / P < V {
                    true => next.wrapping_add(t / P * span.steps()),
                    false => std::ptr::null(),
                };
                full(
                    xp,
                    std::array::from_fn(|i| at(t + i)),
                    span,
                    ws,
                    ahead,
                    &mut acc,
                );
                for (i, a) in acc.iter().enumerate() {
                    store(&mut out[(t + i) * width..][..width], a);
                }
            }
            for t in whole..count {
                let dst = &mut out[t * width..][..width];
                let mut acc = [[[0.0; LANES]; V]; 1];
                load(&mut acc[0], dst);
                one(xp, [at(t)], span, ws, std::ptr::null(), &mut acc);
                store(dst, &acc[0]);
            }
        }
    }
}

/// A stretch of k one pass takes: `rows` runs of `len` inputs, `row` apart in the padded
/// image (several kernel rows when a row's run is short, as conv1's 33 inputs are).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Span {
    rows: usize,
    len: usize,
    row: usize,
}

impl Span {
    fn steps(&self) -> usize {
        self.rows * self.len
    }
}

/// k (`kh` runs of `run` inputs, `row` apart) cut into spans of about `chunk` steps, in
/// order, each with the index of its first step.
fn spans(kh: usize, run: usize, row: usize, chunk: usize) -> Vec<(usize, Span)> {
    if run <= chunk {
        let rows = (chunk / run).min(kh);
        (0..kh)
            .step_by(rows)
            .map(|ky| {
                let rows = rows.min(kh - ky);
                (
                    ky * run,
                    Span {
                        rows,
                        len: run,
                        row,
                    },
                )
            })
            .collect()
    } else {
        (0..kh)
            .flat_map(|ky| {
                (0..run).step_by(chunk).map(move |r| {
                    let len = chunk.min(run - r);
                    (ky * run + r, Span { rows: 1, len, row })
                })
            })
            .collect()
    }
}

/// Weights of a block one pass over the pixels takes in: about 24 KB, which stays in the
/// L1 cache while every tile of the run reads it (a whole block, up to 900 KB in conv3, was
/// streamed from L2 once per tile). Each output's chain along k goes on where the last pass
/// left it, so the floats do not depend on the chunks.
fn chunk_len<const V: usize>() -> usize {
    (384 / V).max(1)
}

/// The sums of `P` pixels go on along `len` more of k: pixel i's inputs at `bases[i]`
/// times one block of `V` vectors of output channels (`ws`, [len][V] lanes), one fused
/// multiply-add per output and step, in order.
#[inline(always)]
fn tile<const V: usize, const P: usize>(
    xp: &[f32],
    bases: [usize; P],
    span: Span,
    ws: &[Lane],
    _ahead: *const Lane,
    acc: &mut [[Lane; V]; P],
) {
    let len = span.len;
    for (rr, ws) in ws.chunks_exact(len * V).take(span.rows).enumerate() {
        let xs: [&[f32]; P] = std::array::from_fn(|i| &xp[bases[i] + rr * span.row..][..len]);
        for (r, wr) in ws.chunks_exact(V).enumerate() {
            for (a, xs) in acc.iter_mut().zip(&xs) {
                let xv = xs[r];
                for (a, wv) in a.iter_mut().zip(wr) {
                    for (a, &wv) in a.iter_mut().zip(wv) {
                        *a = xv.mul_add(wv, *a);
                    }
                }
            }
        }
    }
}

fn load<const V: usize>(acc: &mut [Lane; V], src: &[f32]) {
    for (a, s) in acc.iter_mut().zip(src.chunks_exact(LANES)) {
        a.copy_from_slice(s);
    }
}

fn store<const V: usize>(dst: &mut [f32], acc: &[Lane; V]) {
    for (d, a) in dst.chunks_exact_mut(LANES).zip(acc) {
        d.copy_from_slice(a);
    }
}

/// The tiles in AVX-512 registers, written with its intrinsics: the portable code left
/// some shapes unvectorised (conv2 ran at scalar speed). `_mm512_fmadd_ps` rounds once, as
/// `f32::mul_add` does, so the floats are those of the portable tiles.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::{
        _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_set1_ps, _mm512_setzero_ps, _mm512_storeu_ps,
        _mm_prefetch, _MM_HINT_T0,
    };

    use super::{blocks, Job, Lane, Span};

    /// # Safety
    /// The CPU has AVX-512F.
    #[target_feature(enable = "avx512f,fma")]
    pub unsafe fn run(job: &Job, out: &mut [f32]) {
        // 24 accumulators, the rest of the 32 registers for a block's weights and the
        // broadcast input.
        match job.w.vectors {
            4 => blocks(job, out, tile::<4, 6>, tile::<4, 1>),
            3 => blocks(job, out, tile::<3, 8>, tile::<3, 1>),
            2 => blocks(job, out, tile::<2, 12>, tile::<2, 1>),
            _ => blocks(job, out, tile::<1, 12>, tile::<1, 1>),
        }
    }

    fn tile<const V: usize, const P: usize>(
        xp: &[f32],
        bases: [usize; P],
        span: Span,
        ws: &[Lane],
        ahead: *const Lane,
        acc: &mut [[Lane; V]; P],
    ) {
        // SAFETY: only reached through `run`, whose caller promised AVX-512F.
        #[allow(unsafe_code)]
        unsafe {
            // Two loops, so a tile without a fetch ahead runs the loop it ran before there
            // was one, with no test in it.
            match ahead.is_null() {
                true => sums::<V, P, false>(xp, bases, span, ws, ahead, acc),
                false => sums::<V, P, true>(xp, bases, span, ws, ahead, acc),
            }
        }
    }

    #[target_feature(enable = "avx512f,fma")]
    fn sums<const V: usize, const P: usize, const FETCH: bool>(
        xp: &[f32],
        bases: [usize; P],
        span: Span,
        ws: &[Lane],
        ahead: *const Lane,
        acc: &mut [[Lane; V]; P],
    ) {
        let Span { rows, len, row } = span;
        // Raw pointers inside, checked once here: with slices, each step re-checked every
        // pixel's bound and the pixels' pointers were spilled to the stack. No closures
        // either: they do not inherit the target features, and each load became a call.
        assert!(
            ws.len() >= len * V,
            "direct: weights shorter than the chunk"
        );
        assert!(
            bases.iter().all(|&b| b + len <= xp.len()),
            "direct: a receptive field past the padded image"
        );
        let mut sum = [[_mm512_setzero_ps(); V]; P];
        let mut xs = [xp.as_ptr(); P];
        for i in 0..P {
            for v in 0..V {
                // SAFETY: a lane is 16 floats: one unaligned 512-bit load.
                #[allow(unsafe_code)]
                let l = unsafe { _mm512_loadu_ps(acc[i][v].as_ptr()) };
                sum[i][v] = l;
            }
            // SAFETY: `bases[i] + last <= xp.len()` (asserted).
            #[allow(unsafe_code)]
            let x = unsafe { xp.as_ptr().add(bases[i]) };
            xs[i] = x;
        }
        let mut wv = [_mm512_setzero_ps(); V];
        let mut w = ws.as_ptr().cast::<f32>();
        let mut ahead = ahead;
        for rr in 0..rows {
            for r in rr * row..rr * row + len {
                if FETCH {
                    // A hint: it reads nothing and cannot fault, wherever it points.
                    _mm_prefetch::<_MM_HINT_T0>(ahead.cast::<i8>());
                    ahead = ahead.wrapping_add(1);
                }
                for (v, d) in wv.iter_mut().enumerate() {
                    // SAFETY: rows * len * V lanes of 16 floats are read in all, at most
                    // ws.len() (asserted).
                    #[allow(unsafe_code)]
                    let l = unsafe { _mm512_loadu_ps(w.add(v * super::LANES)) };
                    *d = l;
                }
                // SAFETY: as above; after the span's last step it points just past.
                #[allow(unsafe_code)]
                let next = unsafe { w.add(V * super::LANES) };
                w = next;
                for i in 0..P {
                    // SAFETY: r < (rows - 1) * row + len and `bases[i] + last <= xp.len()`.
                    #[allow(unsafe_code)]
                    let x = unsafe { *xs[i].add(r) };
                    let xv = _mm512_set1_ps(x);
                    for v in 0..V {
                        sum[i][v] = _mm512_fmadd_ps(xv, wv[v], sum[i][v]);
                    }
                }
            }
        }
        for i in 0..P {
            for v in 0..V {
                // SAFETY: as the loads above, a store.
                #[allow(unsafe_code)]
                unsafe {
                    _mm512_storeu_ps(acc[i][v].as_mut_ptr(), sum[i][v])
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_as_wide_as_the_channels_allow() {
        for (c_out, v) in [
            (96, 3),
            (384, 4),
            (256, 4),
            (64, 4),
            (48, 3),
            (32, 2),
            (16, 1),
        ] {
            assert_eq!(vectors_for(c_out), v, "{c_out} channels");
        }
        // 40 channels are 3 vectors: blocks of 3, the last padded.
        assert_eq!(vectors_for(40), 3);
        assert_eq!(vectors_for(3), 1);
        assert_eq!(pixel_runs(10, 4, 2), vec![(0, 4), (4, 6)]);
        assert_eq!(pixel_runs(3, 12, 4), vec![(0, 3)]);
    }

    /// Spans take k in order, each step once: several kernel rows at once when a row's run
    /// is short, a row in pieces when it is long.
    #[test]
    fn spans_cover_k_in_order() {
        for (kh, run, chunk) in [
            (11, 33, 128),
            (5, 480, 96),
            (3, 1152, 96),
            (3, 7, 7),
            (4, 5, 9),
        ] {
            let mut next = 0;
            for (first, span) in spans(kh, run, 1000, chunk) {
                assert_eq!(first, next, "{kh} rows of {run}, chunks of {chunk}");
                assert!(span.steps() <= chunk.max(run), "a span past its chunk");
                assert!(span.rows == 1 || span.len == run, "rows of partial runs");
                next += span.steps();
            }
            assert_eq!(next, kh * run);
        }
    }
}
