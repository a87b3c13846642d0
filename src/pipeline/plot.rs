//! Small raster charts drawn with `image` alone (no plotting dependency): bars and curves.

use image::{Rgb, RgbImage};

const BG: Rgb<u8> = Rgb([255, 255, 255]);
const AXIS: Rgb<u8> = Rgb([40, 40, 40]);
const PALETTE: [Rgb<u8>; 6] = [
    Rgb([31, 119, 180]),
    Rgb([255, 127, 14]),
    Rgb([44, 160, 44]),
    Rgb([214, 39, 40]),
    Rgb([148, 103, 189]),
    Rgb([140, 86, 75]),
];

fn rect(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
    for y in y0.max(0)..y1.min(img.height() as i64) {
        for x in x0.max(0)..x1.min(img.width() as i64) {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

fn axes(img: &mut RgbImage, pad: i64) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    rect(img, pad, h - pad, w - pad, h - pad + 2, AXIS);
    rect(img, pad - 2, pad, pad, h - pad, AXIS);
}

/// A dashed horizontal line at pixel row `y`.
fn dashed(img: &mut RgbImage, pad: i64, y: i64) {
    for x in (pad..img.width() as i64 - pad).step_by(8) {
        rect(img, x, y, x + 4, y + 1, AXIS);
    }
}

/// Vertical bars of values (one colour per bar), with a baseline at 1.0 when it is in range.
/// Labels are not rendered (no font); the caller writes them beside the picture.
pub fn bar_chart(_title: &str, bars: &[(String, f64)]) -> RgbImage {
    let (w, h, pad) = (640u32, 360u32, 30i64);
    let mut img = RgbImage::from_pixel(w, h, BG);
    let max = bars.iter().map(|b| b.1).fold(1.0f64, f64::max);
    let n = bars.len().max(1) as i64;
    let slot = (w as i64 - 2 * pad) / n;
    let y_of = |v: f64| h as i64 - pad - ((v / max) * (h as i64 - 2 * pad) as f64) as i64;
    for (i, (_, v)) in bars.iter().enumerate() {
        let x0 = pad + i as i64 * slot + slot / 6;
        rect(
            &mut img,
            x0,
            y_of(*v),
            x0 + slot * 2 / 3,
            h as i64 - pad,
            PALETTE[i % PALETTE.len()],
        );
    }
    axes(&mut img, pad);
    dashed(&mut img, pad, y_of(1.0));
    img
}

/// Curves (x, y) in one panel, one colour per series, axes from the data's range.
pub fn line_chart(series: &[Vec<(f64, f64)>], w: u32, h: u32) -> RgbImage {
    let pad = 30i64;
    let mut img = RgbImage::from_pixel(w, h, BG);
    let pts = series.iter().flatten();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 >= x1 || y0 >= y1 {
        return img;
    }
    let px = |x: f64| pad + ((x - x0) / (x1 - x0) * (w as i64 - 2 * pad) as f64) as i64;
    let py = |y: f64| h as i64 - pad - ((y - y0) / (y1 - y0) * (h as i64 - 2 * pad) as f64) as i64;
    axes(&mut img, pad);
    if y0 < 0.0 && y1 > 0.0 {
        dashed(&mut img, pad, py(0.0));
    }
    for (k, s) in series.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        for pair in s.windows(2) {
            let (a, b) = (
                (px(pair[0].0), py(pair[0].1)),
                (px(pair[1].0), py(pair[1].1)),
            );
            let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
            for t in 0..=steps {
                let x = a.0 + (b.0 - a.0) * t / steps;
                let y = a.1 + (b.1 - a.1) * t / steps;
                rect(&mut img, x, y, x + 2, y + 2, c);
            }
        }
    }
    img
}
