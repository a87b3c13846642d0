//! Pictures for people: camera frames, colour-mapped depth and top-down floor plans as PNG.

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};

use super::Frame;
use crate::sim::{BlockKind, DronePose, Tri, World};

pub fn save_rgb_png(frame: &Frame, path: &Path) -> Result<()> {
    let img = RgbImage::from_raw(frame.width, frame.height, frame.rgb.clone())
        .context("frame size mismatch")?;
    img.save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// A perceptual colour map (near = warm, far = cool) over [0, max_m].
pub fn depth_to_rgb(depth: f32, max_m: f32) -> [u8; 3] {
    let t = (depth / max_m).clamp(0.0, 1.0);
    // Piecewise-linear approximation of "turbo", reversed so near is red.
    const STOPS: [[f32; 3]; 6] = [
        [0.70, 0.02, 0.02],
        [0.98, 0.45, 0.05],
        [0.95, 0.85, 0.20],
        [0.45, 0.95, 0.45],
        [0.15, 0.60, 0.95],
        [0.20, 0.10, 0.45],
    ];
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let c = |k: usize| ((STOPS[i][k] + (STOPS[i + 1][k] - STOPS[i][k]) * f) * 255.0) as u8;
    [c(0), c(1), c(2)]
}

pub fn save_depth_png(frame: &Frame, max_m: f32, path: &Path) -> Result<()> {
    let mut img = RgbImage::new(frame.width, frame.height);
    for (i, p) in img.pixels_mut().enumerate() {
        *p = Rgb(depth_to_rgb(frame.depth[i], max_m));
    }
    img.save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Top-down plan: floor, walls, furniture (shaded by height), start poses as arrows and an
/// optional trajectory. North (+y) is up.
pub fn top_down_map(
    world: &World,
    starts: &[DronePose],
    path: &[DronePose],
    px_per_m: f32,
) -> RgbImage {
    let (w, h) = world.size;
    let (ox, oy) = world.origin;
    let (iw, ih) = ((w * px_per_m).ceil() as u32, (h * px_per_m).ceil() as u32);
    let mut img = RgbImage::from_pixel(iw, ih, Rgb([236, 232, 222]));
    let to_px = |x: f32, y: f32| ((x - ox) * px_per_m, (oy + h - y) * px_per_m);
    let by_height = |top: f32| {
        let g = (200.0 - 120.0 * (top / world.height_m)).clamp(60.0, 200.0) as u8;
        Rgb([g, (g as f32 * 0.8) as u8, (g as f32 * 0.6) as u8])
    };
    let mut blocks: Vec<_> = world
        .blocks
        .iter()
        .filter(|b| !matches!(b.kind, BlockKind::Floor | BlockKind::Ceiling))
        .collect();
    blocks.sort_by(|a, b| a.max.z.total_cmp(&b.max.z));
    for b in blocks {
        let color = match b.kind {
            BlockKind::Wall => Rgb([45, 45, 55]),
            _ => by_height(b.max.z),
        };
        let (x0, y1) = to_px(b.min.x, b.min.y);
        let (x1, y0) = to_px(b.max.x, b.max.y);
        for y in (y0.max(0.0) as u32)..(y1.min(ih as f32) as u32) {
            for x in (x0.max(0.0) as u32)..(x1.min(iw as f32) as u32) {
                img.put_pixel(x, y, color);
            }
        }
    }
    // Mesh triangles seen from above, the lowest first; floors and ceilings left out.
    let mut tris: Vec<_> = world
        .triangles
        .iter()
        .filter(|t| {
            let top = t.v.iter().map(|v| v.z).fold(f32::MIN, f32::max);
            let bottom = t.v.iter().map(|v| v.z).fold(f32::MAX, f32::min);
            top > 0.05 && bottom < world.height_m - 0.05
        })
        .collect();
    tris.sort_by(|a, b| max_z(a).total_cmp(&max_z(b)));
    for t in tris {
        let p = t.v.map(|v| to_px(v.x, v.y));
        fill_triangle(&mut img, p, by_height(max_z(t)));
    }
    let line = |a: (f32, f32), b: (f32, f32), c: Rgb<u8>, img: &mut RgbImage| {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize).max(1);
        for k in 0..=n {
            let t = k as f32 / n as f32;
            let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (px, py) = (x as i64 + dx, y as i64 + dy);
                if px >= 0 && py >= 0 && (px as u32) < iw && (py as u32) < ih {
                    img.put_pixel(px as u32, py as u32, c);
                }
            }
        }
    };
    for pair in path.windows(2) {
        line(
            to_px(pair[0].pos.x, pair[0].pos.y),
            to_px(pair[1].pos.x, pair[1].pos.y),
            Rgb([30, 110, 230]),
            &mut img,
        );
    }
    for s in starts {
        let a = to_px(s.pos.x, s.pos.y);
        let tip = to_px(s.pos.x + 1.2 * s.yaw.cos(), s.pos.y + 1.2 * s.yaw.sin());
        line(a, tip, Rgb([220, 30, 30]), &mut img);
        let r = 0.25 * px_per_m;
        for k in 0..24 {
            let t = k as f32 / 24.0 * std::f32::consts::TAU;
            line(
                (a.0 + r * t.cos(), a.1 + r * t.sin()),
                (a.0 + r * t.cos(), a.1 + r * t.sin()),
                Rgb([220, 30, 30]),
                &mut img,
            );
        }
    }
    img
}

fn max_z(t: &Tri) -> f32 {
    t.v.iter().map(|v| v.z).fold(f32::MIN, f32::max)
}

/// Fills the pixels whose centres lie in the triangle, and those its edges cross (a wall seen
/// from above is a sliver).
fn fill_triangle(img: &mut RgbImage, p: [(f32, f32); 3], c: Rgb<u8>) {
    let (iw, ih) = (img.width() as f32, img.height() as f32);
    let edge = |a: (f32, f32), b: (f32, f32), x: f32, y: f32| {
        (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)
    };
    let area = edge(p[0], p[1], p[2].0, p[2].1);
    // The pixel range the corners span along one axis, inside the image.
    let span = |coord: fn(&(f32, f32)) -> f32, size: f32| {
        let lo = p.iter().map(coord).fold(f32::MAX, f32::min).max(0.0);
        let hi = p
            .iter()
            .map(coord)
            .fold(f32::MIN, f32::max)
            .min(size - 1.0)
            .max(0.0);
        (lo as u32, hi as u32)
    };
    let ((x0, x1), (y0, y1)) = (span(|q| q.0, iw), span(|q| q.1, ih));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
            let w = [
                edge(p[1], p[2], cx, cy),
                edge(p[2], p[0], cx, cy),
                edge(p[0], p[1], cx, cy),
            ];
            let inside = w.iter().all(|&e| e * area >= 0.0) && area != 0.0;
            if inside && x < img.width() && y < img.height() {
                img.put_pixel(x, y, c);
            }
        }
    }
    for k in 0..3 {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 1 << 16);
        for i in 0..=n {
            let t = i as f32 / n as f32;
            let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            if x >= 0.0 && y >= 0.0 && x < iw && y < ih {
                img.put_pixel(x as u32, y as u32, c);
            }
        }
    }
}
