//! A Tello emulator on loopback that speaks the SDK: it answers commands, streams state at
//! 10 Hz, keeps the 15-second auto-land, flies through a [`FakeWorld`] (reporting a crash as
//! "error collision" when a move hits something), streams its camera as H.264 after
//! "streamon", and can misbehave (drop replies, add latency, go silent after N commands).
//! It sends only to the addresses it is given.

mod stream;
mod world;

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

pub use world::{BodyPose, FakeWorld, FlatWorld};

#[derive(Debug, Clone)]
pub struct FakeOptions {
    /// Where the emulator listens for commands (port 0: any free port).
    pub bind: SocketAddr,
    /// Where the video goes after "streamon" (None: no video).
    pub video_to: Option<SocketAddr>,
    pub video_size: (u32, u32),
    pub video_fps: f32,
    /// Fraction of replies never sent.
    pub drop_replies: f64,
    pub latency: Duration,
    /// Stop answering (and streaming) after this many commands.
    pub silent_after: Option<usize>,
    /// Metres per second of simulated moves (while moving, the state shows speed).
    pub speed_mps: f32,
    /// Reply to a move once it has been flown at `speed_mps`, as the real drone does
    /// (otherwise at once: fast tests).
    pub realtime: bool,
    /// Battery at start, percent, and its drain per minute of flight.
    pub battery: f32,
    pub drain_per_min: f32,
    pub seed: u64,
}

impl Default for FakeOptions {
    fn default() -> Self {
        FakeOptions {
            bind: "127.0.0.1:0".parse().expect("valid address"),
            video_to: None,
            video_size: (960, 720),
            video_fps: 30.0,
            drop_replies: 0.0,
            latency: Duration::ZERO,
            silent_after: None,
            speed_mps: 2.0,
            realtime: false,
            battery: 87.0,
            drain_per_min: 0.0,
            seed: 1,
        }
    }
}

/// What the emulated drone did.
#[derive(Debug, Clone, Default)]
pub struct FakeLog {
    pub received: Vec<String>,
    /// Motion commands executed (each exactly once per execution).
    pub executed: Vec<String>,
    pub flying: bool,
    pub auto_landed: bool,
    pub collisions: usize,
    pub streaming: bool,
    /// Video frames sent, and when the newest ones were encoded (index, time) for latency.
    pub frames_sent: u64,
    pub frame_times: VecDeque<(u64, Instant)>,
    pub pose: BodyPose,
}

#[derive(Debug, Clone, Copy)]
struct Body {
    pose: BodyPose,
    /// Height reached by takeoff.
    hover_m: f32,
    battery: f32,
    moving_until: Option<Instant>,
    last_command: Option<Instant>,
    took_off: Option<Instant>,
}

struct Shared {
    log: Mutex<FakeLog>,
    body: Mutex<Body>,
    world: Mutex<Box<dyn FakeWorld>>,
    stop: AtomicBool,
    silent: AtomicBool,
}

pub struct FakeTello {
    pub addr: SocketAddr,
    shared: Arc<Shared>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl FakeTello {
    /// An emulator over [`FlatWorld`] that streams state to `state_to`.
    pub fn start(state_to: SocketAddr, opts: FakeOptions) -> Result<FakeTello> {
        Self::start_in(state_to, opts, Box::new(FlatWorld))
    }

    /// An emulator flying through `world`.
    pub fn start_in(
        state_to: SocketAddr,
        opts: FakeOptions,
        mut world: Box<dyn FakeWorld>,
    ) -> Result<FakeTello> {
        let sock = UdpSocket::bind(opts.bind)
            .with_context(|| format!("binding the emulated drone to {}", opts.bind))?;
        sock.set_read_timeout(Some(Duration::from_millis(50)))?;
        let addr = sock.local_addr()?;
        let start = world.start();
        let body = Body {
            pose: BodyPose { z_m: 0.0, ..start },
            hover_m: if start.z_m > 0.2 { start.z_m } else { 0.8 },
            battery: opts.battery,
            moving_until: None,
            last_command: None,
            took_off: None,
        };
        let shared = Arc::new(Shared {
            log: Mutex::new(FakeLog {
                pose: body.pose,
                ..Default::default()
            }),
            body: Mutex::new(body),
            world: Mutex::new(world),
            stop: AtomicBool::new(false),
            silent: AtomicBool::new(false),
        });
        let state_out = UdpSocket::bind("127.0.0.1:0").context("binding the state sender")?;
        let mut threads = vec![];
        let (s, o) = (shared.clone(), opts.clone());
        threads.push(std::thread::spawn(move || command_loop(&sock, &s, &o)));
        let (s, drain) = (shared.clone(), opts.drain_per_min);
        threads.push(std::thread::spawn(move || {
            state_loop(&state_out, state_to, &s, drain)
        }));
        if let Some(to) = opts.video_to {
            let (s, o) = (shared.clone(), opts.clone());
            threads.push(std::thread::spawn(move || video_loop(to, &s, &o)));
        }
        Ok(FakeTello {
            addr,
            shared,
            threads,
        })
    }

    pub fn log(&self) -> FakeLog {
        self.shared
            .log
            .lock()
            .map(|l| l.clone())
            .unwrap_or_default()
    }
}

fn command_loop(sock: &UdpSocket, s: &Shared, opts: &FakeOptions) {
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let mut buf = [0u8; 512];
    let mut count = 0usize;
    while !s.stop.load(Ordering::Relaxed) {
        let Ok((n, from)) = sock.recv_from(&mut buf) else {
            continue;
        };
        let text = String::from_utf8_lossy(&buf[..n]).trim().to_string();
        count += 1;
        if opts.silent_after.is_some_and(|k| count > k) {
            s.silent.store(true, Ordering::Relaxed);
            continue;
        }
        let reply = {
            let (Ok(mut l), Ok(mut b), Ok(mut w)) = (s.log.lock(), s.body.lock(), s.world.lock())
            else {
                return;
            };
            l.received.push(text.clone());
            b.last_command = Some(Instant::now());
            let r = apply(&text, &mut b, &mut l, w.as_mut(), opts.speed_mps);
            l.pose = b.pose;
            (r, b.moving_until.filter(|_| opts.realtime))
        };
        let (reply, busy_until) = reply;
        if let Some(t) = busy_until {
            std::thread::sleep(t.saturating_duration_since(Instant::now()));
        }
        if let Some(r) = reply {
            if rng.random::<f64>() >= opts.drop_replies {
                std::thread::sleep(opts.latency);
                let _ = sock.send_to(r.as_bytes(), from);
            }
        }
    }
}

fn state_loop(out: &UdpSocket, to: SocketAddr, s: &Shared, drain_per_min: f32) {
    let mut last = Instant::now();
    while !s.stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
        if s.silent.load(Ordering::Relaxed) {
            continue;
        }
        let line = {
            let (Ok(mut b), Ok(mut l)) = (s.body.lock(), s.log.lock()) else {
                return;
            };
            let dt = last.elapsed().as_secs_f32();
            last = Instant::now();
            if l.flying {
                b.battery = (b.battery - dt / 60.0 * drain_per_min).max(0.0);
                if b.last_command
                    .is_some_and(|t| t.elapsed() > Duration::from_secs(15))
                {
                    l.flying = false;
                    l.auto_landed = true;
                    b.pose.z_m = 0.0;
                }
            }
            state_line(&b, l.flying)
        };
        let _ = out.send_to(line.as_bytes(), to);
    }
}

/// One SDK 2.0 state line; x, y are the emulator's position in cm (no mission pad).
fn state_line(b: &Body, flying: bool) -> String {
    let v = if b.moving_until.is_some_and(|t| Instant::now() < t) {
        5
    } else {
        0
    };
    let h = (b.pose.z_m * 100.0).round() as i32;
    let yaw = (-b.pose.yaw_deg).rem_euclid(360.0).round() as i32;
    let yaw = if yaw > 180 { yaw - 360 } else { yaw };
    let time = b
        .took_off
        .filter(|_| flying)
        .map_or(0, |t| t.elapsed().as_secs());
    format!(
        "mid:-1;x:{:.0};y:{:.0};z:-100;mpry:0,0,0;pitch:0;roll:0;yaw:{yaw};vgx:{v};vgy:0;vgz:0;templ:62;temph:65;tof:{};h:{h};bat:{:.0};baro:190.37;time:{time};agx:0.00;agy:0.00;agz:-1000.00;\r\n",
        b.pose.x_m * 100.0,
        b.pose.y_m * 100.0,
        h + 10,
        b.battery.floor(),
    )
}

fn video_loop(to: SocketAddr, s: &Shared, opts: &FakeOptions) {
    let period = Duration::from_secs_f32(1.0 / opts.video_fps.max(1.0));
    let (w, h) = opts.video_size;
    let mut sender = None;
    let mut next = Instant::now();
    while !s.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now < next {
            std::thread::sleep(next - now);
        }
        next += period;
        if Instant::now() > next + period {
            // Fell behind (a slow render): skip rather than burst.
            next = Instant::now() + period;
        }
        let streaming = s.log.lock().map(|l| l.streaming).unwrap_or(false);
        if !streaming || s.silent.load(Ordering::Relaxed) {
            continue;
        }
        if sender.is_none() {
            match stream::StreamSender::new(to, opts.video_fps) {
                Ok(x) => sender = Some(x),
                Err(e) => {
                    tracing::error!("emulator video: {e:#}");
                    return;
                }
            }
        }
        let pose = s.body.lock().map(|b| b.pose).unwrap_or_default();
        let rgb = match s.world.lock().map(|mut wd| wd.render(pose, w, h)) {
            Ok(Ok(rgb)) => rgb,
            Ok(Err(e)) => {
                tracing::error!("emulator camera: {e:#}");
                return;
            }
            Err(_) => return,
        };
        let t = Instant::now();
        if let Some(tx) = sender.as_mut() {
            if let Err(e) = tx.send(&rgb, w, h) {
                tracing::error!("emulator video: {e:#}");
                return;
            }
        }
        if let Ok(mut l) = s.log.lock() {
            let k = l.frames_sent;
            l.frame_times.push_back((k, t));
            if l.frame_times.len() > 1024 {
                l.frame_times.pop_front();
            }
            l.frames_sent += 1;
        }
    }
}

/// Applies one command to the emulated drone; returns the reply (None for `rc`).
fn apply(
    text: &str,
    b: &mut Body,
    l: &mut FakeLog,
    world: &mut dyn FakeWorld,
    speed: f32,
) -> Option<String> {
    let mut parts = text.split_whitespace();
    let word = parts.next().unwrap_or("");
    let arg: Option<i32> = parts.next().and_then(|v| v.parse().ok());
    let busy = |b: &mut Body, m: f32| {
        b.moving_until = Some(Instant::now() + Duration::from_secs_f32((m / speed).max(0.2)))
    };
    let ok = Some("ok".to_string());
    match (word, arg) {
        ("command", _) => ok,
        ("streamon", _) | ("streamoff", _) => {
            l.streaming = word == "streamon";
            ok
        }
        ("takeoff", _) => {
            if !l.flying {
                l.flying = true;
                b.took_off = Some(Instant::now());
                b.pose.z_m = b.hover_m;
            }
            l.executed.push(text.into());
            busy(b, b.hover_m);
            ok
        }
        ("land", _) | ("emergency", _) => {
            l.flying = false;
            b.pose.z_m = 0.0;
            l.executed.push(text.into());
            ok
        }
        ("forward" | "back" | "left" | "right" | "up" | "down", Some(cm))
            if (20..=500).contains(&cm) && l.flying =>
        {
            let m = cm as f32 / 100.0;
            let (f, s, u) = match word {
                "forward" => (m, 0.0, 0.0),
                "back" => (-m, 0.0, 0.0),
                "left" => (0.0, m, 0.0),
                "right" => (0.0, -m, 0.0),
                "up" => (0.0, 0.0, m),
                _ => (0.0, 0.0, -m),
            };
            let (to, hit) = world.fly(b.pose, f, s, u);
            b.pose = to;
            l.executed.push(text.into());
            busy(b, m);
            if hit {
                l.collisions += 1;
                Some("error collision".into())
            } else {
                ok
            }
        }
        ("cw" | "ccw", Some(d)) if (1..=360).contains(&d) && l.flying => {
            b.pose.yaw_deg += if word == "cw" { -d } else { d } as f32;
            b.pose.yaw_deg = (b.pose.yaw_deg + 540.0).rem_euclid(360.0) - 180.0;
            l.executed.push(text.into());
            busy(b, 0.3);
            ok
        }
        ("rc", _) => None,
        ("battery?", _) => Some(format!("{:.0}", b.battery.floor())),
        ("height?", _) => Some(format!("{}dm", (b.pose.z_m * 10.0).round() as i32)),
        ("tof?", _) => Some(format!("{}mm", (b.pose.z_m * 1000.0).round() as i32 + 100)),
        ("time?", _) => Some(format!(
            "{}s",
            b.took_off
                .filter(|_| l.flying)
                .map_or(0, |t| t.elapsed().as_secs())
        )),
        ("temp?", _) => Some("85~88C".into()),
        _ => Some("error Not joystick".into()),
    }
}

impl Drop for FakeTello {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
