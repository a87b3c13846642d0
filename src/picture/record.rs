//! Episode recordings: the camera frame beside the Q-value heat map over the action grid (as
//! in the paper's appendix figure) and a top-down map with the trajectory so far, as a GIF.

use std::path::Path;

use anyhow::{Context, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::imageops::{self, FilterType};
use image::{Delay, Rgb, RgbImage};

use super::heat_map::heat_map;
use crate::config::Config;
use crate::env::{Environment, SimEnvBuilder};
use crate::model::{frames_to_tensor, AlexNetDuel};
use crate::render::top_down_map;
use crate::rl::argmax;
use crate::sim::{DronePose, Library};

/// The camera frame (RGB, `w` x `h`) scaled to `size` beside the Q-values' heat map over the
/// action grid (`rows` x `cols`): what the drone saw and what it made of it.
pub fn frame_and_q(
    frame: Vec<u8>,
    (w, h): (u32, u32),
    q: &[f32],
    (rows, cols): (usize, usize),
    size: u32,
) -> Result<RgbImage> {
    let cam = imageops::resize(
        &RgbImage::from_raw(w, h, frame).context("frame size")?,
        size,
        size,
        FilterType::Nearest,
    );
    let heat = heat_map(q, rows, cols, size);
    let mut canvas =
        RgbImage::from_pixel(cam.width() + heat.width() + 4, size, Rgb([255, 255, 255]));
    imageops::replace(&mut canvas, &cam, 0, 0);
    imageops::replace(&mut canvas, &heat, (cam.width() + 4) as i64, 0);
    Ok(canvas)
}

/// The action grid Q-values are drawn over: the Tello's three moves in a row, else N x N.
pub fn action_grid(actions: usize, grid: usize) -> (usize, usize) {
    if actions == 3 {
        (1, 3)
    } else {
        (grid, grid)
    }
}

/// An image as PNG bytes.
pub fn png(img: &RgbImage) -> Result<Vec<u8>> {
    let mut out = std::io::Cursor::new(vec![]);
    img.write_to(&mut out, image::ImageFormat::Png)
        .context("encoding a PNG")?;
    Ok(out.into_inner())
}

/// Flies the greedy policy from start `start` of `env` until the first crash (or `max_steps`)
/// and writes the GIF; returns (distance flown, steps).
pub fn record_flight(
    cfg: &Config,
    env_name: &str,
    model: &AlexNetDuel,
    start: usize,
    max_steps: usize,
    out: &Path,
) -> Result<(f32, usize)> {
    let lib = Library::from_config(&cfg.library)?;
    let mut env = SimEnvBuilder::new(cfg, &lib, &[env_name])?.build()?;
    let pose = *env
        .starts()
        .get(start)
        .with_context(|| format!("{env_name} has no start {start}"))?;
    env.place_drone(0, pose)?;
    let (w, h) = env.frame_size();
    let device = crate::model::device_of(&cfg.model)?;
    let n = env.num_actions();
    let (rows, cols) = action_grid(n, cfg.actions.grid as usize);
    let size = h.max(96);
    let mut path: Vec<DronePose> = vec![pose];
    let file =
        std::fs::File::create(out).with_context(|| format!("cannot write {}", out.display()))?;
    let mut gif = GifEncoder::new_with_speed(file, 10);
    gif.set_repeat(Repeat::Infinite)?;
    let mut distance = 0.0;
    let mut steps = 0;
    for _ in 0..max_steps {
        let frame = env.observation(0).to_vec();
        let q = model
            .forward(frames_to_tensor(&[&frame], w as usize, h as usize, &device))
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let seen = frame_and_q(frame, (w, h), &q, (rows, cols), size)?;
        let map = top_down_map(env.world(), &[pose], &path, 8.0);
        let map = imageops::resize(
            &map,
            (map.width() * size / map.height()).max(1),
            size,
            FilterType::Triangle,
        );
        let mut canvas =
            RgbImage::from_pixel(seen.width() + map.width() + 4, size, Rgb([255, 255, 255]));
        imageops::replace(&mut canvas, &seen, 0, 0);
        imageops::replace(&mut canvas, &map, (seen.width() + 4) as i64, 0);
        let rgba = image::DynamicImage::ImageRgb8(canvas).into_rgba8();
        gif.encode_frame(image::Frame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(120, 1),
        ))?;
        let s = env.step(&[argmax(&q)])?[0];
        steps += 1;
        distance = s.episode_m;
        if s.done {
            break;
        }
        path.push(env.poses()[0]);
    }
    Ok((distance, steps))
}
