//! Acting's stride-1 convolutions by Winograd's minimal filtering F(m x m, r x r): each
//! m x m tile of outputs is `A^T [(G g G^T) . (B^T d B)] A` of its (m + r - 1)-wide input
//! window d, so the multiply-adds become alpha^2 products (alpha = m + r - 1) of the tiles'
//! transformed inputs by the transformed weights, each a 1 x 1 convolution over the tiles that
//! the direct kernel's blocks run (`direct::product`); `acting` picks the layers. F(2x2, 3x3)
//! takes 16 products for a tile's 36 multiply-adds, F(3x3, 5x5) 49 for 225: at batch 1 the
//! paper's conv2-5 were most of the frame's convolutions, all near the core's FMA limit
//! already, so only fewer multiply-adds could make them faster.
//!
//! The transforms are exact in real arithmetic; in floats they add a rounding of their own,
//! within the batch path's tolerance (tested). They run in plain mul-then-add loops (never
//! fused), in a fixed order, and each product is one chain along c_in, so the floats still
//! depend on neither the SIMD level nor the cut over threads (tested). The matrices come from
//! Toom-Cook's construction on the points 0, 1, -1, 2, -2, 1/2 (as many as alpha - 1) and
//! infinity, in f64.

use super::conv::Geometry;
use super::direct::{self, Packed};
use super::threads::{for_each, with_scratch};
use crate::widest;

/// (kernel side r, output tile side m) this module takes. F(3x3, 5x5) beat F(2x2, 5x5) on
/// conv2 (13 x 13 tiles' worth of products fewer); F(3x3, 3x3) gained little on conv3-5 for
/// five times the rounding and half again the weights, so 3 x 3 kernels keep F(2x2, 3x3).
const SIZES: [(usize, usize); 2] = [(3, 2), (5, 3)];

/// Channels below which the transforms cost more than the products save (the cpu preset's
/// 16-48-channel layers stay direct).
const MIN_CHANNELS: usize = 64;

/// Products' rows below which the direct kernel's last tile dominates (its tiles are six
/// pixels).
const MIN_TILES: usize = 12;

/// Bytes of one work item's products in flight ([alpha^2][tiles][width]) at most: enough
/// tiles to fill the direct kernel's rows, few enough to stay near a core's L2 for the output
/// transform. Each chunk reads its block's weights again (1.2 MB a block in conv2), so conv2's
/// 9 x 9 tiles go in one (1 MB): cut into chunks of a few rows, it ran slower the smaller the
/// chunks.
const CHUNK_BYTES: usize = 1 << 20;

/// The cut the kernel runs under: in the unit tests, small enough that their layers run in
/// several chunks too.
const CUT_BYTES: usize = if cfg!(test) { 48 << 10 } else { CHUNK_BYTES };

/// A convolution's weights for the Winograd path: the transforms' nonzero coefficients and
/// the alpha^2 products' weights.
pub(super) struct Winograd {
    m: usize,
    alpha: usize,
    /// Rows of B^T: (input offset, coefficient).
    bt: Vec<Vec<(usize, f32)>>,
    /// Rows of A^T: (product index along one axis, coefficient).
    at: Vec<Vec<(usize, f32)>>,
    /// The alpha^2 products (row-major over the alpha x alpha positions), each c_in -> c_out
    /// as a 1 x 1 convolution: block b of product xi is block `b * alpha^2 + xi`.
    products: Packed,
}

impl Winograd {
    /// The products' weights, every block of every product.
    pub(super) fn products(&self) -> &Packed {
        &self.products
    }

    /// Blocks of output channels of the layer.
    pub(super) fn blocks(&self) -> usize {
        self.products.blocks() / (self.alpha * self.alpha)
    }
}

/// The output tile side m for a convolution this path takes, None for one it does not:
/// stride 1, a square 3 or 5 kernel, enough channels and tiles, and the products' multiply-adds
/// at most 0.6 of the direct ones.
pub(super) fn tile_for(g: &Geometry) -> Option<usize> {
    let &(r, m) = SIZES.iter().find(|(r, _)| g.kh == *r && g.kw == *r)?;
    let alpha = m + r - 1;
    let tiles = g.oh.div_ceil(m) * g.ow.div_ceil(m);
    let fits = g.stride == [1, 1] && g.c_in >= MIN_CHANNELS && g.c_out >= MIN_CHANNELS;
    let cheaper = 10 * tiles * alpha * alpha <= 6 * g.n() * r * r;
    (fits && tiles >= MIN_TILES && cheaper).then_some(m)
}

/// The 1 x 1 convolution each product is: `tiles` pixels of c_in channels to c_out, a
/// pixel every `alpha^2` (the inputs lie [tiles][alpha^2][c_in]; product xi's start xi
/// pixels in).
fn product_geometry(c_in: usize, c_out: usize, tiles: usize, alpha: usize) -> Geometry {
    let stride = alpha * alpha;
    Geometry::new(
        [1, c_in, 1, tiles * stride],
        [c_out, c_in, 1, 1],
        [1, stride],
        [0, 0],
    )
    .expect("a 1 x 1 convolution fits any input")
}

/// Toom-Cook's matrices for F(m, r) on `alpha - 1` finite points and infinity, in f64:
/// (A^T [m][alpha], G [alpha][r], B^T [alpha][alpha]).
type Matrices = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>);

fn matrices(m: usize, r: usize) -> Matrices {
    let alpha = m + r - 1;
    let points = &[0.0, 1.0, -1.0, 2.0, -2.0, 0.5, -0.5][..alpha - 1];
    // The polynomial prod (x - p) over `ps`, coefficients lowest first, `alpha` of them.
    let product = |ps: &mut dyn Iterator<Item = f64>| {
        let mut c = vec![0.0; alpha];
        c[0] = 1.0;
        for p in ps {
            for i in (0..alpha).rev() {
                c[i] = if i > 0 { c[i - 1] } else { 0.0 } - p * c[i];
            }
        }
        c
    };
    let mut at = vec![vec![0.0; alpha]; m];
    let mut gm = vec![vec![0.0; r]; alpha];
    let mut bt = vec![vec![0.0; alpha]; alpha];
    for (j, &p) in points.iter().enumerate() {
        let others = || points.iter().enumerate().filter(move |&(l, _)| l != j);
        let d: f64 = others().map(|(_, &q)| p - q).product();
        for (i, row) in at.iter_mut().enumerate() {
            row[j] = p.powi(i as i32);
        }
        for (k, v) in gm[j].iter_mut().enumerate() {
            *v = p.powi(k as i32) / d;
        }
        bt[j] = product(&mut others().map(|(_, &q)| q));
    }
    // The point at infinity: the leading coefficients.
    at[m - 1][alpha - 1] = 1.0;
    gm[alpha - 1][r - 1] = 1.0;
    bt[alpha - 1] = product(&mut points.iter().copied());
    (at, gm, bt)
}

fn nonzeros(rows: &[Vec<f64>]) -> Vec<Vec<(usize, f32)>> {
    rows.iter()
        .map(|row| {
            row.iter()
                .enumerate()
                .filter(|(_, &v)| v != 0.0)
                .map(|(i, &v)| (i, v as f32))
                .collect()
        })
        .collect()
}

/// The weight ([c_out][c_in][r][r]) for tiles of side `m`: `G g G^T` in f64 per pair of
/// channels, rounded once, and each product's weights in the direct kernel's blocks.
pub(super) fn pack(g: &Geometry, m: usize, weight: &[f32]) -> Winograd {
    let r = g.kh;
    let alpha = m + r - 1;
    let (at, gm, bt) = matrices(m, r);
    let (c_in, c_out) = (g.c_in, g.c_out);
    // u[xi][co][ci], one c_out row of every product per item.
    let mut u = vec![0.0f32; alpha * alpha * c_out * c_in];
    {
        let mut rows: Vec<Vec<&mut [f32]>> = (0..c_out).map(|_| Vec::new()).collect();
        for product in u.chunks_mut(c_out * c_in) {
            for (co, row) in product.chunks_mut(c_in).enumerate() {
                rows[co].push(row);
            }
        }
        let filters = weight.chunks_exact(c_in * r * r);
        let work: Vec<_> = rows.into_iter().zip(filters).collect();
        for_each(work, weight.len() * alpha * alpha, |(mut rows, filter)| {
            let mut left = vec![0.0f64; alpha * r];
            for (ci, gk) in filter.chunks_exact(r * r).enumerate() {
                // left = G g ([alpha][r]), then (G g) G^T.
                for (a, l) in left.chunks_exact_mut(r).enumerate() {
                    for (col, l) in l.iter_mut().enumerate() {
                        *l = (0..r).map(|k| gm[a][k] * gk[k * r + col] as f64).sum();
                    }
                }
                for a in 0..alpha {
                    for b in 0..alpha {
                        let v: f64 = (0..r).map(|k| left[a * r + k] * gm[b][k]).sum();
                        rows[a * alpha + b][ci] = v as f32;
                    }
                }
            }
        });
    }
    let pg = product_geometry(c_in, c_out, 1, 1);
    let products = direct::pack_products(&pg, &u, alpha * alpha);
    Winograd {
        m,
        alpha,
        bt: nonzeros(&bt),
        at: nonzeros(&at),
        products,
    }
}

/// Rows of tiles a work item takes: its products' rows at most `budget` bytes (one row at
/// least), cut so the direct kernel is left the fewest pixels past each chunk's last whole
/// tile of six (each of those runs alone, slower than in a tile, which the cost below counts
/// as twice a pixel's), and into as few chunks as that allows (each chunk reads the block's
/// weights again).
fn chunk_rows(tiles_x: usize, tiles_y: usize, row_bytes: usize, budget: usize) -> usize {
    const TILE: usize = 6;
    let most = (budget / row_bytes).clamp(1, tiles_y);
    // The time of the rows cut into chunks of r, in tiles' pixels: a pixel past a chunk's
    // last whole tile counts twice.
    let cost = |r: usize| -> usize {
        (0..tiles_y)
            .step_by(r)
            .map(|ty| {
                let n = r.min(tiles_y - ty) * tiles_x;
                n + n % TILE
            })
            .sum()
    };
    (1..=most)
        .min_by_key(|&r| (cost(r), tiles_y.div_ceil(r)))
        .unwrap_or(1)
}

/// One padded channels-last image's sums (no bias) into `out`, `[blocks][pixels][width]`,
/// each block's then handed with its `sink` to `finish`: `direct::image_sums`' contract.
pub(super) fn image_sums<S: Send>(
    g: &Geometry,
    xp: &[f32],
    w: &Winograd,
    out: &mut [f32],
    sinks: Vec<S>,
    finish: impl Fn(usize, &[f32], S) + Sync,
) {
    let (m, alpha) = (w.m, w.alpha);
    let (tiles_y, tiles_x) = (g.oh.div_ceil(m), g.ow.div_ceil(m));
    let tiles = tiles_y * tiles_x;
    let (width, blocks) = (w.products.width(), w.blocks());
    let pg = product_geometry(g.c_in, g.c_out, tiles, alpha);
    let macs = tiles * alpha * alpha * g.c_in * width * blocks;
    let row_bytes = alpha * alpha * tiles_x * width * 4;
    let rows_per_chunk = chunk_rows(tiles_x, tiles_y, row_bytes, CUT_BYTES);
    let chunks: Vec<(usize, usize)> = (0..tiles_y)
        .step_by(rows_per_chunk)
        .map(|ty| (ty, rows_per_chunk.min(tiles_y - ty)))
        .collect();
    with_scratch([alpha * alpha * tiles * g.c_in], |[v]| {
        transform_inputs(g, xp, w, tiles_x, v);
        let v = &*v;
        let pixels = g.n() * width;
        let one_chunk = chunks.len() == 1;
        // (block, chunk, its pixels of the block's sums, the block's sink where the chunk
        // is the whole block: then it is finished on the thread that summed it).
        let (mut items, mut held) = (vec![], Vec::with_capacity(blocks));
        for (b, (out, sink)) in out.chunks_exact_mut(pixels).zip(sinks).enumerate() {
            let mut sink = Some(sink);
            if !one_chunk {
                held.extend(sink.take());
            }
            let mut rest = out;
            for &(ty, rows) in &chunks {
                let take = ((ty + rows) * m).min(g.oh) * g.ow * width - (ty * m * g.ow * width);
                let (piece, tail) = rest.split_at_mut(take);
                rest = tail;
                items.push((b, (ty, rows), piece, sink.take()));
            }
        }
        for_each(items, macs, |(b, (ty, rows), piece, sink)| {
            let count = rows * tiles_x;
            let scratch = (m + 1) * alpha * width;
            with_scratch([alpha * alpha * count * width, scratch], |[mm, rows]| {
                for (xi, mm) in mm.chunks_exact_mut(count * width).enumerate() {
                    let vx = &v[xi * g.c_in..];
                    let vb = b * alpha * alpha + xi;
                    direct::product(&pg, vx, &w.products, vb, ty * tiles_x, count, mm);
                }
                transform_outputs(g, w, ty, count, mm, rows, piece);
            });
            if let Some(sink) = sink {
                finish(b, piece, sink);
            }
        });
        if !one_chunk {
            let done: Vec<_> = out.chunks_exact(pixels).zip(held).enumerate().collect();
            for_each(done, pixels * blocks, |(b, (out, sink))| {
                finish(b, out, sink)
            });
        }
    });
}

/// Floats between two channel vectors of the input transform's scratch: 256 and 384
/// channels apart, its loads and stores sat a multiple of 4 KB apart, and each load waited
/// on a store it only seemed to depend on (4K aliasing), many times slower than the skewed
/// layout.
const SKEW: usize = 16;

/// Every tile's `B^T d B` into `v`, [tiles][alpha^2][c_in], so each tile's inputs are
/// written in one run; past the padded image's edge the window reads zeros.
fn transform_inputs(g: &Geometry, xp: &[f32], w: &Winograd, tiles_x: usize, v: &mut [f32]) {
    let (alpha, c) = (w.alpha, g.c_in);
    let work_size = v.len() * alpha;
    let rows: Vec<_> = v
        .chunks_mut(tiles_x * alpha * alpha * c)
        .enumerate()
        .collect();
    for_each(rows, work_size, |(ty, row)| {
        with_scratch([2 * alpha * alpha * (c + SKEW)], |[d]| {
            input_row(g, xp, w, ty, row, d)
        })
    });
}

widest!(input_row => input_row_with(
    g: &Geometry,
    xp: &[f32],
    w: &Winograd,
    ty: usize,
    row: &mut [f32],
    scratch: &mut [f32]
));

/// Row `ty` of tiles into `row` ([tiles_x][alpha^2][c_in]).
#[inline(always)]
fn input_row_with(
    g: &Geometry,
    xp: &[f32],
    w: &Winograd,
    ty: usize,
    row: &mut [f32],
    scratch: &mut [f32],
) {
    let (m, alpha, c) = (w.m, w.alpha, g.c_in);
    let cs = c + SKEW;
    let (hp, wp) = (g.h + 2 * g.pad[0], g.w + 2 * g.pad[1]);
    let (d, t) = scratch.split_at_mut(alpha * alpha * cs);
    for (tx, tile) in row.chunks_exact_mut(alpha * alpha * c).enumerate() {
        let (y0, x0) = (ty * m, tx * m);
        for (a, drow) in d.chunks_exact_mut(alpha * cs).enumerate() {
            let y = y0 + a;
            let inside = if y < hp {
                wp.saturating_sub(x0).min(alpha)
            } else {
                0
            };
            for (b, dst) in drow.chunks_exact_mut(cs).enumerate() {
                match b < inside {
                    true => dst[..c].copy_from_slice(&xp[(y * wp + x0 + b) * c..][..c]),
                    false => dst[..c].fill(0.0),
                }
            }
        }
        // t = B^T d, then v = (B^T d) B, on vectors of c channels.
        for (a, terms) in w.bt.iter().enumerate() {
            for b in 0..alpha {
                let dst = &mut t[(a * alpha + b) * cs..][..c];
                combine(dst, terms, d, |i| (i * alpha + b) * cs);
            }
        }
        for a in 0..alpha {
            for (b, terms) in w.bt.iter().enumerate() {
                let dst = &mut tile[(a * alpha + b) * c..][..c];
                combine(dst, terms, t, |i| (a * alpha + i) * cs);
            }
        }
    }
}

/// `dst = sum of coefficient x src[at(index)..]` over `terms`, in their order, mul then
/// add (never fused, so the floats are the same at every vector width). Sixteen lanes at a
/// time through every term, so `dst` is stored once: a pass per term re-read each store
/// straight back, and those unaligned 64-byte stores do not forward to loads.
#[inline(always)]
fn combine(dst: &mut [f32], terms: &[(usize, f32)], src: &[f32], at: impl Fn(usize) -> usize) {
    const L: usize = 16;
    let n = dst.len();
    let Some((&(i0, c0), rest)) = terms.split_first() else {
        dst.fill(0.0);
        return;
    };
    let (first, starts) = (&src[at(i0)..][..n], rest.iter().map(|&(i, _)| at(i)));
    let mut srcs = [(&src[..0], 0.0f32); 8];
    let more = rest.len().min(srcs.len());
    for ((slot, start), &(_, coef)) in srcs.iter_mut().zip(starts).zip(rest) {
        *slot = (&src[start..][..n], coef);
    }
    let whole = n - n % L;
    for j in (0..whole).step_by(L) {
        let mut acc = [0.0f32; L];
        for (a, &s) in acc.iter_mut().zip(&first[j..j + L]) {
            *a = c0 * s;
        }
        for &(s, coef) in &srcs[..more] {
            for (a, &s) in acc.iter_mut().zip(&s[j..j + L]) {
                *a += coef * s;
            }
        }
        dst[j..j + L].copy_from_slice(&acc);
    }
    for j in whole..n {
        let mut a = c0 * first[j];
        for &(s, coef) in &srcs[..more] {
            a += coef * s[j];
        }
        dst[j] = a;
    }
    // Rows of more than nine terms (none of this module's sizes) finish term by term.
    for &(i, coef) in rest.iter().skip(srcs.len()) {
        for (d, &s) in dst.iter_mut().zip(&src[at(i)..][..n]) {
            *d += coef * s;
        }
    }
}

widest!(
    /// The products of `count` tiles from row `ty` on (`mm`, [alpha^2][count][width]) through
    /// `A^T M A`, into their pixels of one block's sums (`piece`, [pixels][width] from output
    /// row `ty * m` on); a tile's pixels past the output's edge are dropped.
    transform_outputs => outputs_with(
    g: &Geometry,
    w: &Winograd,
    ty: usize,
    count: usize,
    mm: &[f32],
    scratch: &mut [f32],
    piece: &mut [f32]
));

#[inline(always)]
fn outputs_with(
    g: &Geometry,
    w: &Winograd,
    ty: usize,
    count: usize,
    mm: &[f32],
    scratch: &mut [f32],
    piece: &mut [f32],
) {
    let (m, alpha, width) = (w.m, w.alpha, w.products.width());
    let tiles_x = g.ow.div_ceil(m);
    let (rows, px) = scratch.split_at_mut(m * alpha * width);
    let px = &mut px[..width];
    for t in 0..count {
        let (tyy, tx) = (ty + t / tiles_x, t % tiles_x);
        // rows[i][xx] = sum over yy of A^T[i][yy] M[yy][xx].
        for (i, terms) in w.at.iter().enumerate() {
            for xx in 0..alpha {
                let dst = &mut rows[(i * alpha + xx) * width..][..width];
                combine(dst, terms, mm, |yy| ((yy * alpha + xx) * count + t) * width);
            }
        }
        for i in 0..m {
            let oy = tyy * m + i;
            if oy >= g.oh {
                break;
            }
            for (j, terms) in w.at.iter().enumerate() {
                let ox = tx * m + j;
                if ox >= g.ow {
                    break;
                }
                combine(px, terms, rows, |xx| (i * alpha + xx) * width);
                let dst = ((oy - ty * m) * g.ow + ox) * width;
                piece[dst..][..width].copy_from_slice(px);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's layers: conv2's 9 x 9 tiles of F(3x3, 5x5) in one chunk, as conv3-5's
    /// 7 x 7 of F(2x2, 3x3); 14 x 14 tiles on a smaller budget in chunks of three rows (42
    /// tiles, whole tiles of six only).
    #[test]
    fn chunks_leave_the_fewest_pixels_past_a_whole_tile() {
        let row_bytes = |alpha: usize, tiles_x: usize| alpha * alpha * tiles_x * 64 * 4;
        assert_eq!(chunk_rows(9, 9, row_bytes(7, 9), CHUNK_BYTES), 9);
        assert_eq!(chunk_rows(7, 7, row_bytes(4, 7), CHUNK_BYTES), 7);
        assert_eq!(chunk_rows(14, 14, row_bytes(6, 14), 384 << 10), 3);
        assert_eq!(chunk_rows(3, 2, 1 << 20, 1 << 19), 1, "one row at least");
    }

    /// A^T [(G g) . (B^T d)] is the correlation of d with g, for every size this path takes.
    #[test]
    fn the_matrices_filter_exactly() {
        for (r, m) in SIZES.into_iter().chain([(3, 4)]) {
            let alpha = m + r - 1;
            let (at, gm, bt) = matrices(m, r);
            let d: Vec<f64> = (0..alpha)
                .map(|i| ((i * 7 + 3) % 11) as f64 - 5.0)
                .collect();
            let gk: Vec<f64> = (0..r).map(|i| ((i * 5 + 1) % 7) as f64 - 2.5).collect();
            let ug: Vec<f64> = gm
                .iter()
                .map(|row| row.iter().zip(&gk).map(|(a, b)| a * b).sum())
                .collect();
            let vd: Vec<f64> = bt
                .iter()
                .map(|row| row.iter().zip(&d).map(|(a, b)| a * b).sum())
                .collect();
            for (i, row) in at.iter().enumerate() {
                let got: f64 = row
                    .iter()
                    .zip(ug.iter().zip(&vd))
                    .map(|(a, (u, v))| a * u * v)
                    .sum();
                let want: f64 = (0..r).map(|k| gk[k] * d[i + k]).sum();
                assert!(
                    (got - want).abs() < 1e-9,
                    "F({m}, {r}) output {i}: {got} vs {want}"
                );
            }
        }
    }
}
