//! A fully connected layer y = x·W + b (x [m][k], W [k][n] as burn stores it) and its
//! gradients, each a gemm cut into blocks of the large dimension so the cores share the
//! weight matrix instead of each streaming all of it. Every output element comes from one
//! block, so results do not depend on the thread count.

// The few-rows kernels in AVX2 and AVX-512 intrinsics run behind `simd::level`'s check.
#![allow(unsafe_code)]

use super::gemm::{matmul, Mat};
use super::layout::transpose;
use super::threads::{for_each, threads};
#[cfg(target_arch = "x86_64")]
use crate::simd::Level;

/// Rows of a block: about an eighth of the dimension, at least 64.
fn block(dim: usize) -> usize {
    dim.div_ceil(8).max(64)
}

/// Columns of a few rows' block: the outputs cut once per thread, in whole cache lines. Each
/// block then streams long runs of every weight row (a whole row on one thread), which the
/// prefetchers follow at the memory's speed; blocks of an eighth of a row, 1 KB runs 8 KB
/// apart in fc6, read it at a fraction of that. Each output's sum runs along k the same way
/// however the columns are cut, so the floats do not depend on the blocks.
fn few_rows_block(n: usize, threads: usize) -> usize {
    n.div_ceil(threads.max(1)).next_multiple_of(16)
}

/// `y [m][n] = x [m][k] · w [k][n] + b [n]`.
pub fn forward(x: &[f32], w: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
    let bn = if m <= FEW_ROWS {
        few_rows_block(n, threads())
    } else {
        block(n)
    };
    forward_in(x, w, b, m, k, n, bn)
}

/// [`forward`] in blocks of `bn` output columns.
fn forward_in(
    x: &[f32],
    w: &[f32],
    b: &[f32],
    m: usize,
    k: usize,
    n: usize,
    bn: usize,
) -> Vec<f32> {
    let mut y = by_column_blocks(m, n, bn, m * k * n, |j0, dst| {
        let cols = dst.len() / m;
        if m <= FEW_ROWS {
            few_rows(dst, x, &w[j0..], m, k, n);
        } else {
            matmul(dst, Mat::rows(x, m, k), Mat::strided(&w[j0..], k, cols, n));
        }
    });
    for row in y.chunks_mut(n) {
        for (v, b) in row.iter_mut().zip(b) {
            *v += b;
        }
    }
    y
}

/// Rows at most which a forward pass reads the weights straight instead of through gemm.
/// Acting asks for one row per drone: gemm packs the whole weight block before it multiplies,
/// and for a row or two that packing is most of the work. Each weight row is read once for
/// all the rows.
pub const FEW_ROWS: usize = 4;

/// dst [m][cols] = x [m][k] · w [k][cols], `w`'s rows `stride` apart: for each k, every row's
/// outputs take x[r][k] times weight row k, in order along k with fused multiply-adds (on
/// this machine the same floats as gemm's for one row, whose microkernel sums the same way).
fn few_rows(dst: &mut [f32], x: &[f32], w: &[f32], m: usize, k: usize, stride: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        let level = crate::simd::level();
        if level >= Level::Avx512 {
            // SAFETY: `simd::level` is never above what the CPU has: here AVX-512F and FMA.
            return unsafe { few_rows_avx512(dst, x, w, m, k, stride) };
        }
        if level >= Level::Avx2 {
            // SAFETY: `simd::level` is never above what the CPU has: here AVX2 and FMA.
            return unsafe { few_rows_avx2(dst, x, w, m, k, stride) };
        }
    }
    few_rows_with(dst, x, w, m, k, stride)
}

/// [`few_rows_with`] in AVX-512 intrinsics, the same operations in the same order: the
/// portable loop's codegen moved with unrelated changes elsewhere in the crate (one build
/// spilled to a stack frame over twice the size and ran the 64-px preset's fc layers slower).
/// Four vectors of columns at a time, each through the pass's eight weight rows.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
fn few_rows_avx512(dst: &mut [f32], x: &[f32], w: &[f32], m: usize, k: usize, stride: usize) {
    use std::arch::x86_64::{
        _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_set1_ps, _mm512_setzero_ps, _mm512_storeu_ps,
    };
    const L: usize = 16;
    let cols = dst.len() / m;
    assert!(
        dst.len() == m * cols && x.len() >= m * k && (k == 0 || w.len() >= (k - 1) * stride + cols),
        "linear: few rows of other shapes"
    );
    dst.fill(0.0);
    let whole = k - k % ROWS_PER_PASS;
    let (wide, narrow) = (cols - cols % (4 * L), cols - cols % L);
    let wp = w.as_ptr();
    for kk in (0..whole).step_by(ROWS_PER_PASS) {
        for (r, acc) in dst.chunks_exact_mut(cols).enumerate() {
            let xr = &x[r * k + kk..][..ROWS_PER_PASS];
            let xv: [_; ROWS_PER_PASS] = std::array::from_fn(|i| _mm512_set1_ps(xr[i]));
            let ap = acc.as_mut_ptr();
            for j in (0..wide).step_by(4 * L) {
                // SAFETY: j + 4L <= cols = acc.len(), and weight row kk + i's columns
                // j .. j + 4L lie below (k - 1) * stride + cols <= w.len() (asserted).
                #[allow(unsafe_code)]
                unsafe {
                    let mut v = [_mm512_setzero_ps(); 4];
                    for (q, v) in v.iter_mut().enumerate() {
                        *v = _mm512_loadu_ps(ap.add(j + q * L));
                    }
                    for (i, &xi) in xv.iter().enumerate() {
                        let row = wp.add((kk + i) * stride + j);
                        for (q, v) in v.iter_mut().enumerate() {
                            *v = _mm512_fmadd_ps(xi, _mm512_loadu_ps(row.add(q * L)), *v);
                        }
                    }
                    for (q, v) in v.iter().enumerate() {
                        _mm512_storeu_ps(ap.add(j + q * L), *v);
                    }
                }
            }
            for j in (wide..narrow).step_by(L) {
                // SAFETY: as above, for one vector of columns.
                #[allow(unsafe_code)]
                unsafe {
                    let mut v = _mm512_loadu_ps(ap.add(j));
                    for (i, &xi) in xv.iter().enumerate() {
                        v = _mm512_fmadd_ps(xi, _mm512_loadu_ps(wp.add((kk + i) * stride + j)), v);
                    }
                    _mm512_storeu_ps(ap.add(j), v);
                }
            }
            for (j, a) in acc.iter_mut().enumerate().skip(narrow) {
                let mut v = *a;
                for (i, &xi) in xr.iter().enumerate() {
                    v = xi.mul_add(w[(kk + i) * stride + j], v);
                }
                *a = v;
            }
        }
    }
    rows_past_the_passes(dst, x, w, m, k, stride, whole);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn few_rows_avx2(dst: &mut [f32], x: &[f32], w: &[f32], m: usize, k: usize, stride: usize) {
    few_rows_with(dst, x, w, m, k, stride)
}

/// Weight rows a pass over the outputs takes in: each output is loaded and stored once per
/// eight multiply-adds instead of once per one, which left the loop bound by the stores, and
/// eight weight rows stream at once.
const ROWS_PER_PASS: usize = 8;

#[inline(always)]
fn few_rows_with(dst: &mut [f32], x: &[f32], w: &[f32], m: usize, k: usize, stride: usize) {
    let cols = dst.len() / m;
    let row = |kk: usize| &w[kk * stride..kk * stride + cols];
    dst.fill(0.0);
    let whole = k - k % ROWS_PER_PASS;
    for kk in (0..whole).step_by(ROWS_PER_PASS) {
        let ws: [&[f32]; ROWS_PER_PASS] = std::array::from_fn(|i| row(kk + i));
        for (r, acc) in dst.chunks_exact_mut(cols).enumerate() {
            let xr = &x[r * k + kk..][..ROWS_PER_PASS];
            for (j, a) in acc.iter_mut().enumerate() {
                // The same chain along k as one row at a time: the same floats.
                let mut v = *a;
                for i in 0..ROWS_PER_PASS {
                    v = xr[i].mul_add(ws[i][j], v);
                }
                *a = v;
            }
        }
    }
    rows_past_the_passes(dst, x, w, m, k, stride, whole);
}

/// Weight rows `whole..k` (fewer than a pass) one at a time, after the passes: both
/// versions of the few-rows loop end so.
#[inline(always)]
fn rows_past_the_passes(
    dst: &mut [f32],
    x: &[f32],
    w: &[f32],
    m: usize,
    k: usize,
    stride: usize,
    whole: usize,
) {
    let cols = dst.len() / m;
    for kk in whole..k {
        let wr = &w[kk * stride..kk * stride + cols];
        for (r, acc) in dst.chunks_exact_mut(cols).enumerate() {
            let xv = x[r * k + kk];
            for (a, &wv) in acc.iter_mut().zip(wr) {
                *a = xv.mul_add(wv, *a);
            }
        }
    }
}

/// `dx [m][k] = dy [m][n] · wᵀ`, each block of `w`'s rows read where it lies: the block's
/// part of dx is made transposed (`[cols][m]`), which gemm reads as a column-major product with
/// the batch's few rows in its microkernel's rows and `w`'s rows, contiguous, in its
/// columns, so nothing of `w` is packed. Laid out as `dx [m][cols]`, the same product made gemm
/// copy all of `w` (75 MB a stream in fc6) into its panels first, most of the op's time.
pub fn backward_x(w: &[f32], dy: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
    let bk = block(k);
    let mut dxt = vec![0.0; k * m];
    let parts: Vec<_> = dxt.chunks_mut(bk * m).enumerate().collect();
    for_each(parts, m * k * n, |(i, dst)| {
        let rows = dst.len() / m;
        matmul(
            dst,
            Mat::rows(&w[i * bk * n..], rows, n),
            Mat::rows(dy, m, n).t(),
        );
    });
    let mut dx = vec![0.0; m * k];
    transpose(&dxt, k, m, &mut dx);
    dx
}

/// An [m][n] product computed by blocks of `bn` columns, `block_fn(j0, dst)` writing columns
/// `j0..` of every row into `dst` ([m][cols], row-major), then laid into place. Each block
/// is an [m][cols] gemm, which gemm turns into cols x m with the long dimension in its
/// microkernel's rows: with the batch's rows there instead (m = 16 for a training share, 2
/// when acting) it fell back to its narrowest kernel, 16 rows wide.
fn by_column_blocks(
    m: usize,
    n: usize,
    bn: usize,
    work: usize,
    block_fn: impl Fn(usize, &mut [f32]) + Sync + Send,
) -> Vec<f32> {
    let mut blocks = vec![0.0; m * n];
    let parts: Vec<_> = blocks.chunks_mut(bn * m).enumerate().collect();
    for_each(parts, work, |(j, dst)| block_fn(j * bn, dst));
    if bn >= n {
        // One block (the head's narrow layers): already in place.
        return blocks;
    }
    let mut out = vec![0.0; m * n];
    for (j, part) in blocks.chunks(bn * m).enumerate() {
        let cols = part.len() / m;
        for (r, src) in part.chunks(cols).enumerate() {
            out[r * n + j * bn..][..cols].copy_from_slice(src);
        }
    }
    out
}

/// `dw [k][n] = xᵀ · dy` and `db [n]` = the column sums of dy.
pub fn backward_weight(
    x: &[f32],
    dy: &[f32],
    m: usize,
    k: usize,
    n: usize,
) -> (Vec<f32>, Vec<f32>) {
    let mut dw = vec![0.0; k * n];
    let bk = block(k);
    let work: Vec<_> = dw.chunks_mut(bk * n).enumerate().collect();
    for_each(work, m * k * n, |(i, dst)| {
        let (r0, rows) = (i * bk, dst.len() / n);
        let lhs = Mat::strided(&x[r0..], m, rows, k).t();
        matmul(dst, lhs, Mat::rows(dy, m, n));
    });
    let mut db = vec![0.0; n];
    for row in dy.chunks(n) {
        for (d, v) in db.iter_mut().zip(row) {
            *d += v;
        }
    }
    (dw, db)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_and_adjoints_match_the_definition() {
        let (m, k, n) = (5, 300, 70);
        let x: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.31).sin()).collect();
        let w: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.17).cos()).collect();
        let b: Vec<f32> = (0..n).map(|i| i as f32 * 0.01).collect();
        let y = forward(&x, &w, &b, m, k, n);
        for r in 0..m {
            for c in 0..n {
                let want: f32 = (0..k).map(|i| x[r * k + i] * w[i * n + c]).sum::<f32>() + b[c];
                assert!((y[r * n + c] - want).abs() < 1e-3, "y[{r}][{c}]");
            }
        }
        let dy: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.7).sin()).collect();
        let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>();
        let zero = vec![0.0; n];
        let lhs = dot(&dy, &forward(&x, &w, &zero, m, k, n));
        let dx = backward_x(&w, &dy, m, k, n);
        let (dw, db) = backward_weight(&x, &dy, m, k, n);
        assert!((lhs - dot(&dx, &x)).abs() < 1e-2 * lhs.abs().max(1.0));
        assert!((lhs - dot(&dw, &w)).abs() < 1e-2 * lhs.abs().max(1.0));
        assert!((db.iter().sum::<f32>() - dy.iter().sum::<f32>()).abs() < 1e-3);
    }

    /// Acting's few rows skip gemm; the products are gemm's up to rounding, with the
    /// columns whole or in blocks, and one output column (the value stream's).
    #[test]
    fn a_few_rows_read_the_weights_straight_and_agree_with_gemm() {
        for (m, k, n) in [(1, 300, 70), (2, 1200, 1000), (3, 7, 1), (4, 64, 517)] {
            let x: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let w: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.13).cos()).collect();
            let b: Vec<f32> = (0..n).map(|i| i as f32 * 0.02).collect();
            let y = forward(&x, &w, &b, m, k, n);
            for threads in [1, 2, 3] {
                let bn = few_rows_block(n, threads);
                assert!(
                    forward_in(&x, &w, &b, m, k, n, bn) == y,
                    "{m}x{k}x{n}: blocks for {threads} threads give other floats"
                );
            }
            for cap in crate::simd::Level::ALL {
                let capped = crate::simd::capped(cap, || forward(&x, &w, &b, m, k, n));
                assert!(
                    capped == y,
                    "{m}x{k}x{n}: {cap:?} differs from the widest path"
                );
            }
            let mut want = vec![0.0; m * n];
            matmul(&mut want, Mat::rows(&x, m, k), Mat::rows(&w, k, n));
            for (i, (got, want)) in y.iter().zip(&want).enumerate() {
                let want = want + b[i % n];
                assert!(
                    (got - want).abs() <= 1e-5 * want.abs().max(1.0),
                    "{m}x{k}x{n} [{i}]: {got} vs {want}"
                );
            }
        }
    }
}
