//! Moving a matrix between row-major layouts: NCHW and channels-last images, a convolution's
//! weights in im2row's column order, a gemm's transposed output.

/// `rows` x `cols` row-major `src` transposed into `dst` (`cols` x `rows`).
pub fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    let (src, dst) = (&src[..rows * cols], &mut dst[..rows * cols]);
    if rows < BAND {
        // Few rows (an image's 3 colours): dst is written nearly in order already.
        for r in 0..rows {
            for (c, v) in src[r * cols..][..cols].iter().enumerate() {
                dst[c * rows + r] = *v;
            }
        }
        return;
    }
    // A band of BAND source rows at a time, read in step, so each dst row gets a run of BAND
    // from one pass instead of one strided store per element.
    let mut r0 = 0;
    while r0 < rows {
        let t = BAND.min(rows - r0);
        let band = &src[r0 * cols..][..t * cols];
        if t == BAND {
            let s: [&[f32]; BAND] = std::array::from_fn(|i| &band[i * cols..][..cols]);
            for (c, d) in dst.chunks_exact_mut(rows).enumerate() {
                for (d, s) in d[r0..r0 + BAND].iter_mut().zip(s) {
                    *d = s[c];
                }
            }
        } else {
            for (c, d) in dst.chunks_exact_mut(rows).enumerate() {
                for (i, d) in d[r0..r0 + t].iter_mut().enumerate() {
                    *d = band[i * cols + c];
                }
            }
        }
        r0 += t;
    }
}

/// Source rows [`transpose`] reads in step.
const BAND: usize = 8;

/// `count` row-major `rows` x `cols` matrices laid end to end, each transposed in place of
/// itself in `dst`.
pub fn transpose_each(src: &[f32], count: usize, rows: usize, cols: usize, dst: &mut [f32]) {
    let size = rows * cols;
    for i in 0..count {
        transpose(
            &src[i * size..][..size],
            rows,
            cols,
            &mut dst[i * size..][..size],
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_and_their_remainder_land_where_the_definition_puts_them() {
        for (rows, cols) in [(19, 7), (8, 1), (16, 33), (5, 9)] {
            let src: Vec<f32> = (0..rows * cols).map(|i| i as f32).collect();
            let mut dst = vec![-1.0; rows * cols];
            transpose(&src, rows, cols, &mut dst);
            for r in 0..rows {
                for c in 0..cols {
                    assert_eq!(
                        dst[c * rows + r],
                        src[r * cols + c],
                        "{rows}x{cols} ({r}, {c})"
                    );
                }
            }
        }
    }

    #[test]
    fn each_matrix_is_transposed_where_it_lies() {
        let src: Vec<f32> = (0..12).map(|i| i as f32).collect();
        let mut dst = vec![0.0; 12];
        transpose_each(&src, 2, 2, 3, &mut dst);
        assert_eq!(dst, [0., 3., 1., 4., 2., 5., 6., 9., 7., 10., 8., 11.]);
        let mut back = vec![0.0; 12];
        transpose_each(&dst, 2, 3, 2, &mut back);
        assert_eq!(back, src);
    }
}
