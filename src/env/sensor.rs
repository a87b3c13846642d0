//! What a real camera adds to a rendered frame, for policies that fly a real drone on weights
//! trained in the simulator (sim-to-real): per-episode light level, colour tint and exposure
//! (a camera's auto-exposure and white balance never match the renderer's), motion blur,
//! per-frame sensor noise, and the Tello's H.264 round trip followed by the same resize
//! `navrl fly` applies to real frames ([`resize_rgb`]). Deterministic for a seed: every drone
//! draws from its own stream, seeded by the run's seed and the drone's index.

use anyhow::{ensure, Context, Result};
use image::imageops::{self, FilterType};
use image::RgbImage;
use openh264::decoder::Decoder;
use openh264::encoder::{
    BitRate, Encoder, EncoderConfig, FrameRate, IntraFramePeriod, RateControlMode,
};
use openh264::formats::{RgbSliceU8, YUVBuffer, YUVSource};
use openh264::OpenH264API;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::config::SensorConfig;

/// The Tello's stream: 960x720 at 30 frames/s (SPEC section 8).
const TELLO_PIXELS: f32 = 960.0 * 720.0;
const TELLO_FPS: f32 = 30.0;
/// Keeps the sensor's draws apart from the drone's action noise under the same seed.
const SENSOR_STREAM: u64 = 0x5E45_0C0D_EC0D_E5EE;

/// `rgb` (`from` = width x height) resized to `to` with the filter `navrl fly` uses on the
/// drone's frames.
pub fn resize_rgb(rgb: &[u8], from: (u32, u32), to: (u32, u32)) -> Result<Vec<u8>> {
    if from == to {
        return Ok(rgb.to_vec());
    }
    let img = RgbImage::from_raw(from.0, from.1, rgb.to_vec())
        .with_context(|| format!("an RGB frame of the wrong size for {}x{}", from.0, from.1))?;
    Ok(imageops::resize(&img, to.0, to.1, FilterType::Triangle).into_raw())
}

/// `src` (`from` = width x height) sampled at the pixel centres of a `to` grid (nearest), so
/// a reward read from a stream-size depth image sees the network's grid.
pub fn resample_nearest(src: &[f32], from: (u32, u32), to: (u32, u32), out: &mut Vec<f32>) {
    out.clear();
    append_nearest(src, from, to, out);
}

/// [`resample_nearest`] appended to `out`.
pub fn append_nearest(src: &[f32], from: (u32, u32), to: (u32, u32), out: &mut Vec<f32>) {
    let pick = |j: u32, n_to: u32, n_from: u32| {
        (((j as f32 + 0.5) * n_from as f32 / n_to as f32) as u32).min(n_from - 1) as usize
    };
    for r in 0..to.1 {
        let row = pick(r, to.1, from.1) * from.0 as usize;
        out.extend((0..to.0).map(|c| src[row + pick(c, to.0, from.0)]));
    }
}

/// One drone's H.264 encoder and decoder: its frames form one stream, as a drone's do.
struct RoundTrip {
    encoder: Encoder,
    decoder: Decoder,
    bitstream: Vec<u8>,
    /// The last picture decoded: what a receiver shows if a frame yields no picture.
    shown: Vec<u8>,
}

impl RoundTrip {
    fn new(kbps: u32, (w, h): (u32, u32)) -> Result<RoundTrip> {
        let bps = kbps as f32 * 1000.0 * (w * h) as f32 / TELLO_PIXELS;
        let config = EncoderConfig::new()
            .rate_control_mode(RateControlMode::Bitrate)
            .bitrate(BitRate::from_bps(bps.max(8000.0) as u32))
            .max_frame_rate(FrameRate::from_hz(TELLO_FPS))
            // Never skip: a skipped frame would leave the drone a whole move behind, while the
            // real one decodes the newest of ~30 frames after a move. Without skipping
            // openh264 warns once (on stderr, before its log level can be set) that it cannot
            // guarantee the bitrate; it still steers its quantiser towards it.
            .skip_frames(false)
            // One thread: the same frames always encode to the same bits.
            .num_threads(1)
            .intra_frame_period(IntraFramePeriod::from_num_frames(TELLO_FPS as u32));
        Ok(RoundTrip {
            encoder: Encoder::with_api_config(OpenH264API::from_source(), config)
                .context("cannot start the H.264 encoder")?,
            decoder: Decoder::new().context("cannot start the H.264 decoder")?,
            bitstream: Vec::with_capacity(1 << 16),
            shown: vec![],
        })
    }

    /// `rgb` encoded and decoded in place; a frame that yields no picture shows the last one
    /// decoded (or, at a stream's start, passes as it is).
    fn pass(&mut self, rgb: &mut [u8], (w, h): (u32, u32)) -> Result<()> {
        let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(rgb, (w as usize, h as usize)));
        let encoded = self.encoder.encode(&yuv).context("encoding a frame")?;
        self.bitstream.clear();
        encoded.write_vec(&mut self.bitstream);
        let decoded = if self.bitstream.is_empty() {
            None
        } else {
            self.decoder
                .decode(&self.bitstream)
                .context("decoding a frame")?
        };
        match decoded {
            Some(d) => {
                ensure!(
                    d.dimensions() == (w as usize, h as usize),
                    "decoded {:?}, not {w}x{h}",
                    d.dimensions()
                );
                d.write_rgb8(rgb);
                self.shown.clear();
                self.shown.extend_from_slice(rgb);
            }
            None if self.shown.len() == rgb.len() => rgb.copy_from_slice(&self.shown),
            None => {}
        }
        Ok(())
    }
}

/// One drone's camera: its draws, this episode's settings, its previous frame, its stream.
struct Lens {
    rng: StdRng,
    /// This episode's light, tint and exposure per channel and 8-bit level.
    tone: Vec<[f32; 3]>,
    blur: f32,
    previous: Vec<f32>,
    codec: Option<RoundTrip>,
}

/// The sensor of every drone of an environment.
pub struct Sensor {
    cfg: SensorConfig,
    lenses: Vec<Lens>,
    render: (u32, u32),
    input: (u32, u32),
    scratch: Vec<f32>,
}

impl Sensor {
    /// `drones` drones numbered from `base` (as the environment's own draws), frames rendered
    /// at `render` and seen at `input`.
    pub fn new(
        cfg: &SensorConfig,
        seed: u64,
        base: usize,
        drones: usize,
        render: (u32, u32),
        input: (u32, u32),
    ) -> Result<Sensor> {
        cfg.validate()?;
        let mut lenses = Vec::with_capacity(drones);
        for k in base..base + drones {
            let s = seed ^ SENSOR_STREAM ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let codec = (cfg.h264_kbps > 0)
                .then(|| RoundTrip::new(cfg.h264_kbps, render))
                .transpose()?;
            lenses.push(Lens {
                rng: StdRng::seed_from_u64(s),
                tone: vec![],
                blur: 0.0,
                previous: vec![],
                codec,
            });
        }
        let mut sensor = Sensor {
            cfg: cfg.clone(),
            lenses,
            render,
            input,
            scratch: vec![],
        };
        for i in 0..drones {
            sensor.new_episode(i);
        }
        Ok(sensor)
    }

    /// Drone `i` starts an episode: new light, tint, exposure and blur; no blur from the last
    /// episode's frame; the stream restarts at a keyframe.
    pub fn new_episode(&mut self, i: usize) {
        let c = &self.cfg;
        let l = &mut self.lenses[i];
        let mut around = |r: f32| {
            if r > 0.0 {
                l.rng.random_range(1.0 - r..=1.0 + r)
            } else {
                1.0
            }
        };
        let level = around(c.light);
        let gain = [
            level * around(c.tint),
            level * around(c.tint),
            level * around(c.tint),
        ];
        let e = around(c.exposure);
        let gamma = if e < 1.0 { 1.0 / (2.0 - e) } else { e };
        l.tone = (0..256)
            .map(|v| {
                let x = (v as f32 / 255.0).powf(gamma);
                gain.map(|g| (x * g).clamp(0.0, 1.0) * 255.0)
            })
            .collect();
        l.blur = if c.blur > 0.0 {
            l.rng.random_range(0.0..=c.blur)
        } else {
            0.0
        };
        l.previous.clear();
        if let Some(codec) = l.codec.as_mut() {
            codec.encoder.force_intra_frame();
            codec.shown.clear();
        }
    }

    /// Drone `i`'s observation (`input` size) from its rendered frame (`render` size).
    pub fn observe(&mut self, i: usize, rgb: &[u8], out: &mut Vec<u8>) -> Result<()> {
        let (render, input) = (self.render, self.input);
        ensure!(
            rgb.len() == (render.0 * render.1 * 3) as usize,
            "a {}-byte frame is not {}x{} RGB",
            rgb.len(),
            render.0,
            render.1
        );
        let (photometric, noise) = (self.cfg.photometric(), self.cfg.noise);
        let l = &mut self.lenses[i];
        let mut bytes = if photometric {
            let f = &mut self.scratch;
            f.clear();
            f.extend(
                rgb.iter()
                    .enumerate()
                    .map(|(k, &v)| l.tone[v as usize][k % 3]),
            );
            if l.blur > 0.0 {
                if l.previous.len() == f.len() {
                    for (x, p) in f.iter_mut().zip(&l.previous) {
                        *x = (1.0 - l.blur) * *x + l.blur * p;
                    }
                }
                l.previous.clone_from(f);
            }
            if noise > 0.0 {
                f.iter()
                    .map(|x| (x + noise * gaussian(&mut l.rng)).round().clamp(0.0, 255.0) as u8)
                    .collect()
            } else {
                f.iter().map(|x| x.round() as u8).collect()
            }
        } else {
            rgb.to_vec()
        };
        if let Some(codec) = l.codec.as_mut() {
            codec.pass(&mut bytes, render)?;
        }
        *out = if render == input {
            bytes
        } else {
            resize_rgb(&bytes, render, input)?
        };
        Ok(())
    }
}

/// A standard normal draw (Box-Muller).
fn gaussian(rng: &mut StdRng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4:3 test picture with edges (where the codec and the blur show).
    fn picture(w: u32, h: u32, shift: u32) -> Vec<u8> {
        let mut v = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let on = ((x + shift) / 8 + y / 8).is_multiple_of(2);
                v.extend_from_slice(if on { &[200, 60, 40] } else { &[30, 90, 180] });
            }
        }
        v
    }

    fn run(cfg: &SensorConfig, seed: u64) -> Vec<Vec<u8>> {
        let render = cfg.render_size((32, 32));
        let mut s = Sensor::new(cfg, seed, 0, 2, render, (32, 32)).unwrap();
        let mut out = vec![];
        for t in 0..4 {
            for i in 0..2 {
                let mut o = vec![];
                s.observe(i, &picture(render.0, render.1, t * 3 + i as u32), &mut o)
                    .unwrap();
                out.push(o);
            }
            if t == 1 {
                s.new_episode(1);
            }
        }
        out
    }

    #[test]
    fn off_is_the_identity_and_each_effect_changes_frames_deterministically() {
        let off = SensorConfig::default();
        assert!(!off.active());
        let frames = run(&off, 1);
        assert_eq!(
            frames[0],
            picture(32, 32, 0),
            "no sensor: the frame as rendered"
        );
        let on = [
            SensorConfig {
                light: 0.4,
                ..off.clone()
            },
            SensorConfig {
                tint: 0.2,
                ..off.clone()
            },
            SensorConfig {
                exposure: 0.5,
                ..off.clone()
            },
            SensorConfig {
                blur: 0.8,
                ..off.clone()
            },
            SensorConfig {
                noise: 8.0,
                ..off.clone()
            },
            SensorConfig {
                h264_kbps: 300,
                ..off.clone()
            },
        ];
        for cfg in on {
            assert!(cfg.active());
            let a = run(&cfg, 7);
            assert_eq!(a, run(&cfg, 7), "{cfg:?}: the same seed, the same frames");
            assert_eq!(a.len(), frames.len());
            assert!(
                a.iter().all(|f| f.len() == 32 * 32 * 3),
                "{cfg:?}: input size"
            );
            assert_ne!(a, frames, "{cfg:?} changes the frames");
            if cfg.blur == 0.0 && cfg.h264_kbps == 0 {
                assert_ne!(a, run(&cfg, 8), "{cfg:?}: another seed, other draws");
            }
        }
    }

    #[test]
    fn nearest_resampling_picks_the_pixel_under_each_centre() {
        let src: Vec<f32> = (0..12).map(|v| v as f32).collect(); // 4 x 3
        let mut out = vec![];
        resample_nearest(&src, (4, 3), (2, 1), &mut out);
        assert_eq!(out, [5.0, 7.0]);
        resample_nearest(&src, (4, 3), (4, 3), &mut out);
        assert_eq!(out, src);
    }

    #[test]
    fn the_round_trip_renders_at_the_stream_size_and_keeps_the_picture() {
        let cfg = SensorConfig {
            h264_kbps: 3000,
            ..SensorConfig::default()
        };
        assert_eq!(cfg.render_size((64, 64)), (320, 240));
        let mut s = Sensor::new(&cfg, 1, 0, 1, (320, 240), (64, 64)).unwrap();
        let src = picture(320, 240, 0);
        let mut o = vec![];
        s.observe(0, &src, &mut o).unwrap();
        let clean = resize_rgb(&src, (320, 240), (64, 64)).unwrap();
        let diff = o
            .iter()
            .zip(&clean)
            .map(|(&a, &b)| (a as f32 - b as f32).abs())
            .sum::<f32>()
            / clean.len() as f32;
        assert!(diff > 0.0 && diff < 12.0, "mean difference {diff}");
        assert!(SensorConfig {
            stream_width: 321,
            ..cfg
        }
        .validate()
        .is_err());
    }
}
