//! The one place navrl calls the `gemm` crate (already built for burn-flex's matmul): a
//! checked, safe view of its raw-pointer API.

// gemm's entry point takes raw pointers and strides.
#![allow(unsafe_code)]

/// A read-only strided matrix: element (r, c) is `data[r * rs + c * cs]`.
#[derive(Clone, Copy)]
pub struct Mat<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
    pub cs: usize,
}

impl<'a> Mat<'a> {
    /// A row-major `rows` x `cols` matrix.
    pub fn rows(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols)
    }

    /// `rows` x `cols` of a row-major matrix whose rows are `row_stride` apart: a block of
    /// columns of a wider one.
    pub fn strided(data: &'a [f32], rows: usize, cols: usize, row_stride: usize) -> Self {
        Mat {
            data,
            rows,
            cols,
            rs: row_stride,
            cs: 1,
        }
    }

    /// The transpose, without moving data.
    pub fn t(self) -> Self {
        Mat {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
            ..self
        }
    }
}

/// One past the largest index a strided `rows` x `cols` matrix touches.
fn span(rows: usize, cols: usize, rs: usize, cs: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * rs + (cols - 1) * cs + 1
    }
}

/// `dst = lhs · rhs`, with `dst` row-major `lhs.rows` x `rhs.cols`. Single-threaded: navrl
/// splits work across cores itself, by chunks whose results do not depend on the thread count.
pub fn matmul(dst: &mut [f32], lhs: Mat, rhs: Mat) {
    let (m, k, n) = (lhs.rows, lhs.cols, rhs.cols);
    assert_eq!(rhs.rows, k, "matmul: inner dimensions differ");
    assert!(span(m, n, n, 1) <= dst.len(), "matmul: dst too short");
    assert!(
        span(m, k, lhs.rs, lhs.cs) <= lhs.data.len(),
        "matmul: lhs too short"
    );
    assert!(
        span(k, n, rhs.rs, rhs.cs) <= rhs.data.len(),
        "matmul: rhs too short"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        dst[..m * n].fill(0.0);
        return;
    }
    let stride = |s: usize| s as isize;
    // SAFETY: the asserts above keep every index gemm reads or writes inside the slices; `dst`
    // is borrowed mutably, so it cannot alias `lhs` or `rhs`.
    #[allow(unsafe_code)]
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            stride(n),
            false,
            lhs.data.as_ptr(),
            stride(lhs.cs),
            stride(lhs.rs),
            rhs.data.as_ptr(),
            stride(rhs.cs),
            stride(rhs.rs),
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: Mat, b: Mat) -> Vec<f32> {
        let mut out = vec![0.0; a.rows * b.cols];
        for r in 0..a.rows {
            for c in 0..b.cols {
                out[r * b.cols + c] = (0..a.cols)
                    .map(|i| a.data[r * a.rs + i * a.cs] * b.data[i * b.rs + c * b.cs])
                    .sum();
            }
        }
        out
    }

    #[test]
    fn strided_and_transposed_products_match_the_definition() {
        let a: Vec<f32> = (0..12).map(|i| i as f32 * 0.5 - 2.0).collect();
        let b: Vec<f32> = (0..20).map(|i| (i as f32).sin()).collect();
        let (ma, mb) = (Mat::rows(&a, 3, 4), Mat::rows(&b, 4, 5));
        let mut out = vec![9.0; 15];
        matmul(&mut out, ma, mb);
        let want = naive(ma, mb);
        for (x, y) in out.iter().zip(&want) {
            assert!((x - y).abs() < 1e-5);
        }
        // A transposed view (aᵀ · a, 4x4) and a block of columns (b's middle three, 4x3).
        for (l, r) in [(ma.t(), ma), (ma, Mat::strided(&b[1..], 4, 3, 5))] {
            let mut out = vec![9.0; l.rows * r.cols];
            matmul(&mut out, l, r);
            for (x, y) in out.iter().zip(&naive(l, r)) {
                assert!((x - y).abs() < 1e-4);
            }
        }
    }

    #[test]
    #[should_panic(expected = "rhs too short")]
    fn a_view_past_its_slice_is_refused() {
        let a = vec![1.0; 6];
        let mut out = vec![0.0; 4];
        matmul(&mut out, Mat::rows(&a, 2, 3), Mat::rows(&a, 3, 2).t().t());
        matmul(&mut out, Mat::rows(&a, 2, 3), Mat::rows(&a[..5], 3, 2));
    }
}
