//! Moving a matrix between row-major layouts: NCHW and channels-last images, a convolution's
//! weights in im2row's column order, a gemm's transposed output.

/// `rows` x `cols` row-major `src` transposed into `dst` (`cols` x `rows`).
pub fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    for r in 0..rows {
        for (c, v) in src[r * cols..][..cols].iter().enumerate() {
            dst[c * rows + r] = *v;
        }
    }
}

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
