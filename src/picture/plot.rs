//! Small raster charts drawn with `image` and an 8x8 bitmap font (no plotting dependency):
//! titled bar charts with labels and values, line charts with axes ranges and a legend, and a
//! grid of panels.

use font8x8::legacy::BASIC_LEGACY;
use image::{Rgb, RgbImage};

const BG: Rgb<u8> = Rgb([255, 255, 255]);
const AXIS: Rgb<u8> = Rgb([40, 40, 40]);
const GRID: Rgb<u8> = Rgb([150, 150, 150]);
const PALETTE: [Rgb<u8>; 6] = [
    Rgb([31, 119, 180]),
    Rgb([255, 127, 14]),
    Rgb([44, 160, 44]),
    Rgb([214, 39, 40]),
    Rgb([148, 103, 189]),
    Rgb([140, 86, 75]),
];
/// One glyph cell of the 8x8 font.
const CHAR_W: i64 = 8;
/// Room left of the y axis (tick labels), right of the plot, above (title) and below (labels).
const PAD_L: i64 = 56;
const PAD_R: i64 = 16;
const PAD_T: i64 = 28;
const PAD_B: i64 = 40;

fn colour(k: usize) -> Rgb<u8> {
    PALETTE[k % PALETTE.len()]
}

fn rect(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
    for y in y0.max(0)..y1.min(img.height() as i64) {
        for x in x0.max(0)..x1.min(img.width() as i64) {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

/// Writes `s` with its top-left corner at (x, y); characters beyond ASCII become '?'.
pub fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, c: Rgb<u8>) {
    for (i, ch) in s.chars().enumerate() {
        let glyph = BASIC_LEGACY[if ch.is_ascii() {
            ch as usize
        } else {
            b'?' as usize
        }];
        let gx = x + i as i64 * CHAR_W;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 1 {
                    rect(
                        img,
                        gx + col,
                        y + row as i64,
                        gx + col + 1,
                        y + row as i64 + 1,
                        c,
                    );
                }
            }
        }
    }
}

fn text_centred(img: &mut RgbImage, cx: i64, y: i64, s: &str, c: Rgb<u8>) {
    text(img, cx - s.chars().count() as i64 * CHAR_W / 2, y, s, c);
}

/// Short tick labels: 3 significant digits, k/M suffixes for large values.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a >= 1e6 {
        format!("{:.1}M", v / 1e6)
    } else if a >= 1e4 {
        format!("{:.0}k", v / 1e3)
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// The plot area inside the paddings, with data ranges mapped onto it.
struct Frame {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    left: i64,
    right: i64,
    top: i64,
    bottom: i64,
}

impl Frame {
    fn new(img: &RgbImage, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> Frame {
        Frame {
            x0,
            x1,
            y0,
            y1,
            left: PAD_L,
            right: img.width() as i64 - PAD_R,
            top: PAD_T,
            bottom: img.height() as i64 - PAD_B,
        }
    }

    fn px(&self, x: f64) -> i64 {
        self.left + ((x - self.x0) / (self.x1 - self.x0) * (self.right - self.left) as f64) as i64
    }

    fn py(&self, y: f64) -> i64 {
        self.bottom - ((y - self.y0) / (self.y1 - self.y0) * (self.bottom - self.top) as f64) as i64
    }

    /// Axes, y ticks at the bottom, middle and top, and a dashed line at `mark` when in range.
    fn draw_axes(&self, img: &mut RgbImage, mark: Option<f64>) {
        rect(
            img,
            self.left,
            self.bottom,
            self.right,
            self.bottom + 2,
            AXIS,
        );
        rect(img, self.left - 2, self.top, self.left, self.bottom, AXIS);
        for v in [self.y0, (self.y0 + self.y1) / 2.0, self.y1] {
            let y = self.py(v);
            rect(img, self.left - 6, y, self.left - 2, y + 1, AXIS);
            let s = tick(v);
            text(
                img,
                self.left - 8 - s.len() as i64 * CHAR_W,
                y - 4,
                &s,
                AXIS,
            );
        }
        if let Some(m) = mark.filter(|m| *m > self.y0 && *m < self.y1) {
            let y = self.py(m);
            for x in (self.left..self.right).step_by(8) {
                rect(img, x, y, x + 4, y + 1, GRID);
            }
        }
    }
}

/// The frame of a bar chart: y from 0 to a little above the largest value (and at least 1.0,
/// the normalisation reference).
fn bar_frame(img: &RgbImage, values: impl Iterator<Item = f64>) -> Frame {
    let max = values.fold(1.0f64, f64::max) * 1.1;
    Frame::new(img, (0.0, 1.0), (0.0, max))
}

/// One bar from the x axis up to `v`, its value written above it.
fn bar(img: &mut RgbImage, f: &Frame, (x0, x1): (i64, i64), v: f64, c: Rgb<u8>, digits: usize) {
    rect(img, x0, f.py(v), x1, f.bottom, c);
    text_centred(
        img,
        (x0 + x1) / 2,
        f.py(v) - 10,
        &format!("{v:.digits$}"),
        AXIS,
    );
}

/// An interval drawn over a bar: a vertical line from `lo` to `hi` with caps (bounds beyond the
/// frame are cut at its edges; an infinite one, no interval, draws nothing).
fn whisker(img: &mut RgbImage, f: &Frame, x: i64, lo: f64, hi: f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return;
    }
    let (top, bottom) = (f.py(hi).max(f.top), f.py(lo.max(0.0)).min(f.bottom));
    rect(img, x, top, x + 1, bottom + 1, AXIS);
    for y in [top, bottom] {
        rect(img, x - 4, y, x + 5, y + 1, AXIS);
    }
}

/// Vertical bars (one colour per bar) with their values on top and labels below, y from 0,
/// and a dashed line at 1.0 (the normalisation reference) when it is in range.
pub fn bar_chart(title: &str, bars: &[(String, f64)]) -> RgbImage {
    let n = bars.len().max(1) as i64;
    let w = (PAD_L + PAD_R + n * 64).max(480) as u32;
    let mut img = RgbImage::from_pixel(w, 360, BG);
    let f = bar_frame(&img, bars.iter().map(|b| b.1));
    let slot = (f.right - f.left) / n;
    let max_chars = ((slot - 4) / CHAR_W).max(1) as usize;
    for (i, (label, v)) in bars.iter().enumerate() {
        let x0 = f.left + i as i64 * slot + slot / 6;
        let x1 = x0 + slot * 2 / 3;
        bar(&mut img, &f, (x0, x1), *v, colour(i), 2);
        let cx = (x0 + x1) / 2;
        // Long labels wrap onto two lines at a '-' or are cut.
        let (a, b) = split_label(label, max_chars);
        text_centred(&mut img, cx, f.bottom + 8, &a, AXIS);
        text_centred(&mut img, cx, f.bottom + 20, &b, AXIS);
    }
    f.draw_axes(&mut img, Some(1.0));
    text_centred(&mut img, w as i64 / 2, 8, title, AXIS);
    img
}

/// Bars in groups (one group per row of a table, one colour per series, a legend on top),
/// values on the bars, y from 0, a dashed line at 1.0 when it is in range.
pub fn grouped_bar_chart(
    title: &str,
    series: &[&str],
    groups: &[(String, Vec<f64>)],
    whiskers: &[Vec<(f64, f64)>],
) -> RgbImage {
    let per = series.len().max(1) as i64;
    let n = groups.len().max(1) as i64;
    let width = 36i64;
    let w = (PAD_L + PAD_R + n * (per * width + width))
        .max(480)
        .max(title.len() as i64 * CHAR_W + 16) as u32;
    let mut img = RgbImage::from_pixel(w, 380, BG);
    let tops = whiskers.iter().flatten().map(|w| w.1);
    let values = groups.iter().flat_map(|g| g.1.iter().copied());
    let mut f = bar_frame(&img, values.chain(tops).filter(|v| v.is_finite()));
    f.top += 16;
    let slot = (f.right - f.left) / n;
    for (gi, (label, values)) in groups.iter().enumerate() {
        let x0 = f.left + gi as i64 * slot + (slot - per * width) / 2;
        // A value not there yet (a cell no seed has finished) draws no bar.
        for (si, v) in values.iter().enumerate().filter(|(_, v)| v.is_finite()) {
            let bx = x0 + si as i64 * width;
            bar(&mut img, &f, (bx + 2, bx + width - 2), *v, colour(si), 1);
            if let Some(&(lo, hi)) = whiskers.get(gi).and_then(|g| g.get(si)) {
                whisker(&mut img, &f, bx + width / 2, lo, hi);
            }
        }
        text_centred(
            &mut img,
            f.left + gi as i64 * slot + slot / 2,
            f.bottom + 8,
            label,
            AXIS,
        );
    }
    f.draw_axes(&mut img, Some(1.0));
    text_centred(&mut img, w as i64 / 2, 8, title, AXIS);
    let mut lx = f.left + 8;
    for (si, name) in series.iter().enumerate() {
        rect(&mut img, lx, PAD_T + 2, lx + 12, PAD_T + 10, colour(si));
        text(&mut img, lx + 16, PAD_T + 2, name, AXIS);
        lx += 24 + name.len() as i64 * CHAR_W;
    }
    img
}

fn split_label(label: &str, max: usize) -> (String, String) {
    let cut = |s: &str| s.chars().take(max).collect::<String>();
    if label.chars().count() <= max {
        return (label.to_string(), String::new());
    }
    match label.rfind('-') {
        Some(i) => (cut(&label[..i]), cut(&label[i + 1..])),
        None => (cut(label), String::new()),
    }
}

/// Named curves (x, y) in one panel: axes from the data's range (and 0 when it is crossed,
/// dashed), x range printed under the axis, a legend in the top-left corner.
pub fn line_chart(
    title: &str,
    x_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
    w: u32,
    h: u32,
) -> RgbImage {
    let mut img = RgbImage::from_pixel(w, h, BG);
    text_centred(&mut img, w as i64 / 2, 8, title, AXIS);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in series.iter().flat_map(|s| s.1.iter()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 >= x1 {
        text_centred(&mut img, w as i64 / 2, h as i64 / 2, "no data yet", AXIS);
        return img;
    }
    if y0 >= y1 {
        (y0, y1) = (y0 - 1.0, y1 + 1.0);
    }
    let f = Frame::new(&img, (x0, x1), (y0, y1));
    f.draw_axes(&mut img, Some(0.0));
    text(&mut img, f.left, f.bottom + 8, &tick(x0), AXIS);
    let end = tick(x1);
    text(
        &mut img,
        f.right - end.len() as i64 * CHAR_W,
        f.bottom + 8,
        &end,
        AXIS,
    );
    text_centred(
        &mut img,
        (f.left + f.right) / 2,
        f.bottom + 24,
        x_label,
        AXIS,
    );
    for (k, (name, s)) in series.iter().enumerate() {
        let c = colour(k);
        for pair in s.windows(2) {
            let (a, b) = (
                (f.px(pair[0].0), f.py(pair[0].1)),
                (f.px(pair[1].0), f.py(pair[1].1)),
            );
            let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
            for t in 0..=steps {
                let x = a.0 + (b.0 - a.0) * t / steps;
                let y = a.1 + (b.1 - a.1) * t / steps;
                rect(&mut img, x, y, x + 2, y + 2, c);
            }
        }
        let ly = f.top + 4 + k as i64 * 12;
        rect(&mut img, f.left + 8, ly + 3, f.left + 24, ly + 5, c);
        text(&mut img, f.left + 28, ly, name, AXIS);
    }
    img
}

/// Panels of equal size laid out left to right, `cols` per row.
pub fn panels(imgs: &[RgbImage], cols: usize) -> RgbImage {
    let cols = cols.clamp(1, imgs.len().max(1));
    let (pw, ph) = imgs
        .iter()
        .fold((1, 1), |(w, h), i| (w.max(i.width()), h.max(i.height())));
    let rows = imgs.len().div_ceil(cols).max(1) as u32;
    let mut out = RgbImage::from_pixel(pw * cols as u32, ph * rows, BG);
    for (i, p) in imgs.iter().enumerate() {
        let (ox, oy) = ((i % cols) as u32 * pw, (i / cols) as u32 * ph);
        image::imageops::replace(&mut out, p, ox as i64, oy as i64);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ink(img: &RgbImage, c: Rgb<u8>) -> usize {
        img.pixels().filter(|p| **p == c).count()
    }

    #[test]
    fn text_draws_glyphs_and_bars_scale_with_values() {
        let mut img = RgbImage::from_pixel(40, 10, BG);
        text(&mut img, 0, 0, "MSF", AXIS);
        assert!(ink(&img, AXIS) > 20, "glyphs drawn");
        let a = bar_chart("t", &[("a".into(), 1.0), ("b".into(), 2.0)]);
        let (first, second) = (ink(&a, colour(0)), ink(&a, colour(1)));
        assert!(
            second > first * 19 / 10 && second < first * 21 / 10,
            "{first} {second}"
        );
    }

    #[test]
    fn line_chart_draws_each_series_and_survives_flat_or_empty_data() {
        let s = vec![
            ("e2e".to_string(), vec![(0.0, 0.0), (10.0, 5.0)]),
            ("last2".to_string(), vec![(0.0, 1.0), (10.0, 1.0)]),
        ];
        let img = line_chart("returns", "steps", &s, 400, 200);
        assert!(ink(&img, colour(0)) > 100 && ink(&img, colour(1)) > 100);
        line_chart(
            "flat",
            "steps",
            &[("x".into(), vec![(0.0, 1.0), (1.0, 1.0)])],
            200,
            100,
        );
        line_chart("empty", "steps", &[], 200, 100);
        let groups = [
            ("condo".into(), vec![1.0, 0.5]),
            ("cloud".into(), vec![1.0, 2.0]),
        ];
        let g = grouped_bar_chart("msf", &["e2e", "meta"], &groups, &[]);
        assert!(ink(&g, colour(0)) > 0 && ink(&g, colour(1)) > ink(&g, colour(0)));
        // Intervals add axis-coloured ink; an infinite one adds none.
        let bounds = vec![vec![(0.8, 1.2), (0.2, 0.9)], vec![(0.9, 1.1), (1.5, 2.6)]];
        let with = grouped_bar_chart("msf", &["e2e", "meta"], &groups, &bounds);
        assert!(ink(&with, AXIS) > ink(&g, AXIS) + 40);
        let inf = vec![vec![(f64::NEG_INFINITY, f64::INFINITY); 2]; 2];
        assert_eq!(
            ink(
                &grouped_bar_chart("msf", &["e2e", "meta"], &groups, &inf),
                AXIS
            ),
            ink(&g, AXIS)
        );
        let grid = panels(&[img.clone(), img.clone(), img], 2);
        assert_eq!((grid.width(), grid.height()), (800, 400));
    }
}
