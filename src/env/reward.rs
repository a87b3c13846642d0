//! The depth-window reward and crash rule (SPEC section 5, after the original `avg_depth`).

use crate::env::RewardConfig;

/// C: the mean of the smallest `low_fraction` of normalised depths in the centre window.
/// The window is (H/n) x (W/n), n = max(mean_depth_m / divisor, 1), slightly above centre.
/// `scratch` is reused between calls so the env step does not allocate.
pub fn centre_depth(
    depth_m: &[f32],
    width: usize,
    height: usize,
    cfg: &RewardConfig,
    scratch: &mut Vec<f32>,
) -> f32 {
    let max = cfg.max_depth_m;
    let mean = clipped_sum(depth_m, max) / (depth_m.len().max(1) as f32 * max);
    let n = (mean * max / cfg.window_divisor_m).max(1.0);
    let (h, w) = (height as f32, width as f32);
    let (gh, gw) = (h / n, w / n);
    let top = (cfg.top_shift * h * (n - 1.0) / (2.0 * n)).max(0.0).trunc();
    let left = (w * (n - 1.0) / (2.0 * n)).max(0.0).trunc();
    let (r0, r1) = (
        top.round() as usize,
        ((top + gh).round() as usize).min(height),
    );
    let (c0, c1) = (
        left.round() as usize,
        ((left + gw).round() as usize).min(width),
    );
    scratch.clear();
    for r in r0..r1.max(r0 + 1).min(height) {
        let row = &depth_m[r * width..(r + 1) * width];
        scratch.extend(
            row[c0..c1.max(c0 + 1).min(width)]
                .iter()
                .map(|d| d.min(max) / max),
        );
    }
    let k = ((cfg.low_fraction * scratch.len() as f32).round() as usize).clamp(1, scratch.len());
    scratch.select_nth_unstable_by(k - 1, f32::total_cmp);
    scratch[..k].iter().sum::<f32>() / k as f32
}

/// The sum of `min(d, max)` in eight interleaved partial sums: a single running sum is one
/// long chain of dependent adds, most of the reward's cost at 227x227.
fn clipped_sum(depth_m: &[f32], max: f32) -> f32 {
    let mut lanes = [0.0f32; 8];
    let chunks = depth_m.chunks_exact(8);
    let tail: f32 = chunks.remainder().iter().map(|d| d.min(max)).sum();
    for c in chunks {
        for (l, &d) in lanes.iter_mut().zip(c) {
            *l += d.min(max);
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// (reward, crashed): C itself while C stays above the threshold, else -1 and a crash.
pub fn depth_reward(c: f32, cfg: &RewardConfig) -> (f32, bool) {
    if c < cfg.crash_threshold {
        (-1.0, true)
    } else {
        (c, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn cfg() -> RewardConfig {
        Config::load("tiny", &[]).unwrap().reward
    }

    #[test]
    fn uniform_far_wall_gives_its_normalised_depth() {
        let d = vec![6.0; 40 * 30];
        let c = centre_depth(&d, 40, 30, &cfg(), &mut vec![]);
        assert!((c - 0.6).abs() < 1e-6);
        assert_eq!(depth_reward(c, &cfg()), (c, false));
    }

    #[test]
    fn near_obstacle_in_the_window_crashes_but_one_at_the_edge_does_not() {
        let (w, h) = (40, 30);
        // Far room (mean 9 m -> n = 3, window 13 x 10 near the centre).
        let mut d = vec![9.0; w * h];
        for r in 10..18 {
            for c in 17..23 {
                d[r * w + c] = 0.3; // a pole right ahead
            }
        }
        let c = centre_depth(&d, w, h, &cfg(), &mut vec![]);
        assert!((c - 0.03).abs() < 1e-6, "{c}");
        assert_eq!(depth_reward(c, &cfg()), (-1.0, true));
        let mut d = vec![9.0; w * h];
        for r in 0..h {
            d[r * w] = 0.3; // a wall at the far left edge is outside the window
        }
        let c = centre_depth(&d, w, h, &cfg(), &mut vec![]);
        assert!(c > 0.8, "{c}");
    }

    #[test]
    fn close_room_uses_the_whole_image() {
        // Mean depth below the divisor: n = 1, the window is the whole image.
        let (w, h) = (20, 20);
        let mut d = vec![0.5; w * h];
        d[0] = 0.1;
        assert!(cfg().window_divisor_m > 0.5);
        let c = centre_depth(&d, w, h, &cfg(), &mut vec![]);
        // The 5% smallest of 400 values = 20 values: one 0.01 and nineteen 0.05.
        assert!((c - (0.01 + 19.0 * 0.05) / 20.0).abs() < 1e-5, "{c}");
    }
}
