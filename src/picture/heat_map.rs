//! Q-values drawn as a grid of cells over the action grid.

use image::{Rgb, RgbImage};

use crate::render::depth_to_rgb;
use crate::rl::argmax;

/// The Q-values as a grid of cells (rows x cols = the action grid), warm = high; the chosen
/// action is framed in white.
pub fn heat_map(q: &[f32], rows: usize, cols: usize, size: u32) -> RgbImage {
    let (lo, hi) = q
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let best = argmax(q);
    let (cw, ch) = (size / cols as u32, size / rows as u32);
    let mut img = RgbImage::new(cw * cols as u32, ch * rows as u32);
    for (a, &v) in q.iter().enumerate() {
        let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
        let c = Rgb(depth_to_rgb(1.0 - t, 1.0));
        let (x0, y0) = ((a % cols) as u32 * cw, (a / cols) as u32 * ch);
        for y in y0..y0 + ch {
            for x in x0..x0 + cw {
                let edge =
                    a == best && (x < x0 + 2 || y < y0 + 2 || x + 2 >= x0 + cw || y + 2 >= y0 + ch);
                img.put_pixel(x, y, if edge { Rgb([255, 255, 255]) } else { c });
            }
        }
    }
    img
}
