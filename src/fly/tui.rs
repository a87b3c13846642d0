//! The flight display: on a terminal, a status board redrawn every step with the camera frame
//! in true-colour half blocks and the Q-value of each action; in the run directory, `live.png`
//! (frame and Q heat map) for a second screen. Off a terminal only `live.png` is written.

use std::fmt::Write as _;
use std::io::{IsTerminal, Write as _};
use std::path::PathBuf;
use std::time::Duration;

use image::imageops::{self, FilterType};
use image::RgbImage;

use crate::picture::heat_map;
use crate::tello::VideoFrame;

const ACTIONS: [&str; 3] = ["forward", "cw", "ccw"];

#[derive(Debug, Clone, Default)]
pub struct Status {
    pub mode: &'static str,
    pub battery: Option<i32>,
    pub height_cm: Option<i32>,
    pub link_age: Option<Duration>,
    pub step: u64,
    pub last_action: Option<usize>,
    pub q: Vec<f32>,
    pub episode_m: f32,
    pub flights_m: Vec<f32>,
    pub loss: Option<f32>,
    pub pinned: usize,
    pub learning: bool,
}

pub struct Display {
    tty: bool,
    live: PathBuf,
}

impl Display {
    pub fn new(live: PathBuf) -> Display {
        Display {
            tty: std::io::stdout().is_terminal(),
            live,
        }
    }

    pub fn show(&mut self, s: &Status, frame: &VideoFrame) {
        if let Err(e) = self.write_live(s, frame) {
            tracing::debug!("live.png: {e:#}");
        }
        if self.tty {
            let mut out = std::io::stdout().lock();
            let _ = out.write_all(board(s, frame).as_bytes());
            let _ = out.flush();
        }
    }

    fn write_live(&self, s: &Status, frame: &VideoFrame) -> anyhow::Result<()> {
        let img = RgbImage::from_raw(frame.width, frame.height, frame.rgb.clone())
            .ok_or_else(|| anyhow::anyhow!("frame size"))?;
        let w = 320;
        let h = (w as u64 * frame.height as u64 / frame.width.max(1) as u64) as u32;
        let small = imageops::resize(&img, w, h, FilterType::Triangle);
        let mut canvas = RgbImage::new(w, h + w / 3);
        imageops::replace(&mut canvas, &small, 0, 0);
        if s.q.len() == 3 {
            imageops::replace(&mut canvas, &heat_map(&s.q, 1, 3, w), 0, h as i64);
        }
        let tmp = self.live.with_extension("png.tmp");
        canvas.save_with_format(&tmp, image::ImageFormat::Png)?;
        std::fs::rename(&tmp, &self.live)?;
        Ok(())
    }
}

/// The whole screen: status lines, the camera, the Q-values, the keys.
fn board(s: &Status, frame: &VideoFrame) -> String {
    let mut b = String::from("\x1b[H\x1b[2J");
    let opt = |v: Option<i32>, unit: &str| v.map_or("?".into(), |x| format!("{x}{unit}"));
    let _ = writeln!(
        b,
        "navrl fly  | mode {:<8} | battery {:>4} | height {:>6} | link {:>6} | step {}",
        s.mode,
        opt(s.battery, "%"),
        opt(s.height_cm, "cm"),
        s.link_age
            .map_or("?".into(), |a| format!("{:.1}s", a.as_secs_f64())),
        s.step
    );
    let flown: f32 = s.flights_m.iter().sum::<f32>() + s.episode_m;
    let _ = writeln!(
        b,
        "safe flight {:.1} m now, {} crashes, {:.1} m flown{}",
        s.episode_m,
        s.flights_m.len(),
        flown,
        if s.learning {
            format!(
                " | learning: loss {}, {} expert steps",
                s.loss.map_or("-".into(), |l| format!("{l:.4}")),
                s.pinned
            )
        } else {
            String::new()
        }
    );
    let (cols, rows) = (64u32, 24u32);
    let img = RgbImage::from_raw(frame.width, frame.height, frame.rgb.clone())
        .map(|i| imageops::resize(&i, cols, rows * 2, FilterType::Triangle));
    if let Some(img) = img {
        for r in 0..rows {
            for c in 0..cols {
                let (t, u) = (img.get_pixel(c, 2 * r), img.get_pixel(c, 2 * r + 1));
                let _ = write!(
                    b,
                    "\x1b[38;2;{};{};{}m\x1b[48;2;{};{};{}m\u{2580}",
                    t[0], t[1], t[2], u[0], u[1], u[2]
                );
            }
            b.push_str("\x1b[0m\n");
        }
    }
    for (a, name) in ACTIONS.iter().enumerate() {
        let q = s.q.get(a).copied().unwrap_or(0.0);
        let mark = if s.last_action == Some(a) { '>' } else { ' ' };
        let _ = writeln!(b, "{mark} {name:<8} Q {q:>8.3}");
    }
    b.push_str(
        "keys: t take over/release  w/a/d (arrows) fly  c mark crash  l land  x/space EMERGENCY\n",
    );
    b
}
