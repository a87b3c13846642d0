//! Tello driver figures on loopback against the emulator: command round-trip time, video
//! latency from the emulator's encode to a decoded RGB frame in navrl, and H.264 decode rate
//! at the real drone's 960x720. Prints a table; `cargo bench --bench tello`.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use navrl::config::Config;
use navrl::fly::SimWorld;
use navrl::tello::fake::{BodyPose, FakeOptions, FakeTello, FakeWorld};
use navrl::tello::{Command, Query, Tello, TelloConfig, VideoReceiver};
use openh264::decoder::Decoder;
use openh264::encoder::{Encoder, EncoderConfig, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer, YUVSource};
use openh264::OpenH264API;

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn free() -> std::net::SocketAddr {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
}

fn main() {
    let (w, h) = (960, 720);
    let state = free();
    let video =
        VideoReceiver::start("127.0.0.1:0".parse().unwrap(), [127, 0, 0, 1].into()).unwrap();
    let fake = FakeTello::start(
        state,
        FakeOptions {
            video_to: Some(video.addr),
            video_size: (w, h),
            video_fps: 30.0,
            ..Default::default()
        },
    )
    .unwrap();
    let tello = Tello::connect(TelloConfig {
        drone: fake.addr,
        local: "127.0.0.1:0".parse().unwrap(),
        state,
        ..TelloConfig::default()
    })
    .unwrap();

    let mut rtt: Vec<f64> = (0..500)
        .map(|_| {
            let t = Instant::now();
            tello.send(Command::Read(Query::Battery)).unwrap();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!(
        "command round trip (battery?, 500x): p50 {:.3} ms  p99 {:.3} ms",
        pct(&mut rtt, 0.5),
        pct(&mut rtt, 0.99)
    );

    tello.send(Command::StreamOn).unwrap();
    let mut seen: Vec<(u64, Instant)> = vec![];
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(6) {
        if let Some(f) = video.newest() {
            if seen.last().is_none_or(|&(s, _)| f.seq > s) {
                seen.push((f.seq, f.decoded_at));
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let sent = fake.log().frame_times;
    let mut lat: Vec<f64> = seen
        .iter()
        .filter_map(|&(s, at)| {
            sent.iter()
                .find(|&&(k, _)| k == s)
                .map(|&(_, t)| (at - t).as_secs_f64() * 1e3)
        })
        .collect();
    let st = video.stats();
    println!(
        "video {w}x{h} @ 30 fps for 6 s: {} decoded, {} published, {} errors; encode->RGB latency p50 {:.1} ms  p99 {:.1} ms  ({} frames matched)",
        st.decoded,
        st.published,
        st.errors,
        pct(&mut lat, 0.5),
        pct(&mut lat, 0.99),
        lat.len()
    );

    // Decode rate without the 30 fps source: a flight through Condo, encoded up front.
    let cfg = Config::load("cpu", &[]).unwrap();
    let mut world = SimWorld::new(&cfg, "condo", 0, w, h).unwrap();
    let config = EncoderConfig::new()
        .skip_frames(false)
        .rate_control_mode(RateControlMode::Off)
        .qp(QpRange::new(20, 30));
    let mut enc = Encoder::with_api_config(OpenH264API::from_source(), config).unwrap();
    let mut pose: BodyPose = world.start();
    let mut stream = vec![];
    for _ in 0..60 {
        let rgb = world.render(pose, w, h).unwrap();
        let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (w as usize, h as usize)));
        enc.encode(&yuv).unwrap().write_vec(&mut stream);
        pose = world.fly(pose, 0.05, 0.0, 0.0).0;
        pose.yaw_deg += 1.0;
    }
    let mut dec = Decoder::new().unwrap();
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    let t = Instant::now();
    let mut n = 0;
    for nal in openh264::nal_units(&stream) {
        if let Ok(Some(yuv)) = dec.decode(nal) {
            let (dw, dh) = yuv.dimensions();
            yuv.write_rgb8(&mut rgb[..dw * dh * 3]);
            n += 1;
        }
    }
    n += dec.flush_remaining().map_or(0, |v| v.len());
    let s = t.elapsed().as_secs_f64();
    println!(
        "H.264 decode + YUV->RGB, {w}x{h}, Condo flight, one core: {n} frames in {:.2} s = {:.0} frames/s ({:.2} ms/frame, {} kB/frame)",
        s,
        n as f64 / s,
        s * 1e3 / n as f64,
        stream.len() / 60 / 1000
    );
}
