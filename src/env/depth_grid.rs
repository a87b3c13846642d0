//! The meta phase's auxiliary target: how far the view reaches in each action's direction.

/// Mean normalised depth (clipped at `max_depth_m`, divided by it) of each cell of a
/// `grid` x `grid` split of a depth image, row-major from the top left: the same cells the
/// perception action space steers towards.
pub fn depth_grid(
    depth_m: &[f32],
    width: usize,
    height: usize,
    grid: usize,
    max_depth_m: f32,
) -> Vec<f32> {
    let mut out = Vec::with_capacity(grid * grid);
    for gy in 0..grid {
        let (r0, r1) = (
            gy * height / grid,
            ((gy + 1) * height / grid).max(gy * height / grid + 1),
        );
        for gx in 0..grid {
            let (c0, c1) = (
                gx * width / grid,
                ((gx + 1) * width / grid).max(gx * width / grid + 1),
            );
            let mut sum = 0.0;
            for r in r0..r1.min(height) {
                sum += depth_m[r * width + c0..r * width + c1.min(width)]
                    .iter()
                    .map(|d| d.min(max_depth_m))
                    .sum::<f32>();
            }
            let n = (r1.min(height) - r0) * (c1.min(width) - c0);
            out.push(sum / (n.max(1) as f32 * max_depth_m));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_cell_averages_its_own_pixels_clipped_and_normalised() {
        // 4x2 image, 2x2 grid: left half 1 m and 3 m rows, right half beyond the clip.
        let depth = [1.0, 1.0, 20.0, 20.0, 3.0, 3.0, 5.0, 7.0];
        let g = depth_grid(&depth, 4, 2, 2, 10.0);
        assert_eq!(g, vec![0.1, 1.0, 0.3, 0.6]);
    }

    #[test]
    fn a_grid_finer_than_the_image_still_gives_every_cell_a_pixel() {
        let g = depth_grid(&[2.0, 4.0], 2, 1, 3, 10.0);
        assert_eq!(g.len(), 9);
        assert!(g.iter().all(|v| (0.0..=1.0).contains(v)));
    }
}
