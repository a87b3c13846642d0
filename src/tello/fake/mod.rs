//! A Tello emulator on loopback that speaks the SDK: it answers commands, streams state at
//! 10 Hz (showing each move in progress: speeds, a turning yaw, a changing height), keeps the
//! 15-second auto-land, flies through a [`FakeWorld`], streams its camera as H.264 after
//! "streamon", and misbehaves the ways real drones do: replies lost while the command still
//! executes, commands lost on their way, latency, a drone that goes silent, a one-way fade
//! (commands still arrive and execute, nothing comes back), and collisions answered by a plain
//! `error`, by nothing or by `ok`, with the drone hovering on or its motors stopped on the
//! floor (what a Tello answers to a hit is undocumented; SPEC section 8). It sends only to the
//! addresses it is given, and answers one client: the sender of its first datagram (others
//! are counted in [`FakeLog::foreign`] and ignored).

mod body;
mod stream;
mod world;

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::sender::SenderFilter;
use body::Body;
pub use stream::encoded_stream;
pub use world::{BodyPose, FakeWorld, FlatWorld};

/// What the emulated drone answers to a move that hits something.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CollisionReply {
    /// A plain `error`, as users report from moves that went wrong.
    #[default]
    Error,
    /// Nothing at all.
    Silent,
    /// `ok`, as after a move that simply ended early.
    Ok,
}

impl std::str::FromStr for CollisionReply {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "error" => CollisionReply::Error,
            "silent" | "none" => CollisionReply::Silent,
            "ok" => CollisionReply::Ok,
            _ => bail!("a collision reply is error, silent or ok, not {s:?}"),
        })
    }
}

#[derive(Debug, Clone)]
pub struct FakeOptions {
    /// Where the emulator listens for commands (port 0: any free port).
    pub bind: SocketAddr,
    /// Where the video goes after "streamon" (None: no video).
    pub video_to: Option<SocketAddr>,
    pub video_size: (u32, u32),
    pub video_fps: f32,
    /// Fraction of replies never sent (the command still executes).
    pub drop_replies: f64,
    /// Fraction of commands lost on their way (never executed, never answered).
    pub drop_commands: f64,
    pub latency: Duration,
    /// Stop hearing, answering and streaming after this many commands.
    pub silent_after: Option<usize>,
    /// A one-way fade after this many commands: later commands still arrive and execute,
    /// but no reply, state or video comes back.
    pub fade_after: Option<usize>,
    /// The answer to a move that hits something.
    pub collision_reply: CollisionReply,
    /// A hit stops the motors: the drone drops to the floor (h = 0) and must take off again.
    pub hit_stops_motors: bool,
    /// Metres per second of simulated moves (while moving, the state shows speed).
    pub speed_mps: f32,
    /// Degrees per second of simulated turns.
    pub turn_dps: f32,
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
            drop_commands: 0.0,
            latency: Duration::ZERO,
            silent_after: None,
            fade_after: None,
            collision_reply: CollisionReply::Error,
            hit_stops_motors: false,
            speed_mps: 2.0,
            turn_dps: 180.0,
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
    /// Datagrams from other senders than the drone's client, ignored.
    pub foreign: u64,
    /// When the drone went quiet (`silent_after` or `fade_after`): where a fault begins.
    pub muted_at: Option<Instant>,
}

struct Shared {
    log: Mutex<FakeLog>,
    body: Mutex<Body>,
    world: Mutex<Box<dyn FakeWorld>>,
    stop: AtomicBool,
    /// Nothing goes out: silent (nothing comes in either) or faded (commands still do).
    mute: AtomicBool,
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
        let hover_m = if start.z_m > 0.2 { start.z_m } else { 0.8 };
        let body = Body::new(BodyPose { z_m: 0.0, ..start }, hover_m, opts.battery);
        let shared = Arc::new(Shared {
            log: Mutex::new(FakeLog {
                pose: body.pose,
                ..Default::default()
            }),
            body: Mutex::new(body),
            world: Mutex::new(world),
            stop: AtomicBool::new(false),
            mute: AtomicBool::new(false),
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
    // The drone's one client: the address of the first datagram (the SDK's "command"). A
    // client restarted on the same host comes back from another port and is answered there.
    let mut client: Option<SenderFilter> = None;
    while !s.stop.load(Ordering::Relaxed) {
        let Ok((n, from)) = sock.recv_from(&mut buf) else {
            continue;
        };
        let senders = client.get_or_insert_with(|| SenderFilter::new(from.ip(), "command"));
        if !senders.accept(from) {
            if let Ok(mut l) = s.log.lock() {
                l.foreign = senders.foreign();
            }
            continue;
        }
        let text = String::from_utf8_lossy(&buf[..n]).trim().to_string();
        if opts.drop_commands > 0.0 && rng.random::<f64>() < opts.drop_commands {
            continue;
        }
        count += 1;
        let silent = opts.silent_after.is_some_and(|k| count > k);
        let faded = opts.fade_after.is_some_and(|k| count > k);
        if silent || faded {
            s.mute.store(true, Ordering::Relaxed);
            if let Ok(mut l) = s.log.lock() {
                l.muted_at.get_or_insert_with(Instant::now);
            }
        }
        if silent {
            continue;
        }
        let reply = {
            let (Ok(mut l), Ok(mut b), Ok(mut w)) = (s.log.lock(), s.body.lock(), s.world.lock())
            else {
                return;
            };
            l.received.push(text.clone());
            b.last_command = Some(Instant::now());
            let r = apply(&text, &mut b, &mut l, w.as_mut(), opts);
            l.pose = b.pose;
            (r, b.busy_until().filter(|_| opts.realtime))
        };
        let (reply, busy_until) = reply;
        if let Some(t) = busy_until {
            std::thread::sleep(t.saturating_duration_since(Instant::now()));
        }
        if let Some(r) = reply.filter(|_| !faded) {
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
        if s.mute.load(Ordering::Relaxed) {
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
                    let down = BodyPose { z_m: 0.0, ..b.pose };
                    b.drop_to(down);
                }
            }
            b.state_line(l.flying, Instant::now())
        };
        let _ = out.send_to(line.as_bytes(), to);
    }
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
        if !streaming || s.mute.load(Ordering::Relaxed) {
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
        let pose = s
            .body
            .lock()
            .map(|b| b.shown(Instant::now()))
            .unwrap_or_default();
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

/// Applies one command to the emulated drone; returns the reply (None for `rc`, and for a
/// collision with `CollisionReply::Silent`).
fn apply(
    text: &str,
    b: &mut Body,
    l: &mut FakeLog,
    world: &mut dyn FakeWorld,
    opts: &FakeOptions,
) -> Option<String> {
    let mut parts = text.split_whitespace();
    let word = parts.next().unwrap_or("");
    let arg: Option<i32> = parts.next().and_then(|v| v.parse().ok());
    let speed = opts.speed_mps.max(0.01);
    let ok = Some("ok".to_string());
    let moves = [
        "forward", "back", "left", "right", "up", "down", "cw", "ccw",
    ];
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
                let up = BodyPose {
                    z_m: b.hover_m,
                    ..b.pose
                };
                b.fly_to(up, 0.0, b.hover_m / speed, false);
            }
            l.executed.push(text.into());
            ok
        }
        ("land", _) => {
            l.flying = false;
            let down = BodyPose { z_m: 0.0, ..b.pose };
            b.fly_to(down, 0.0, b.pose.z_m / speed, false);
            l.executed.push(text.into());
            ok
        }
        ("emergency", _) => {
            l.flying = false;
            b.drop_to(BodyPose { z_m: 0.0, ..b.pose });
            l.executed.push(text.into());
            ok
        }
        (w, _) if moves.contains(&w) && !l.flying => Some("error Motor stop".into()),
        ("forward" | "back" | "left" | "right" | "up" | "down", Some(cm))
            if (20..=500).contains(&cm) =>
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
            let from = b.pose;
            let (mut to, hit) = world.fly(from, f, s, u);
            let [df, dl, du] = from.body_offset(to);
            let secs = (df * df + dl * dl + du * du).sqrt() / speed;
            l.executed.push(text.into());
            if !hit {
                b.fly_to(to, 0.0, secs.max(0.2), false);
                return ok;
            }
            l.collisions += 1;
            if opts.hit_stops_motors {
                l.flying = false;
                to.z_m = 0.0;
            }
            b.fly_to(to, 0.0, secs.max(0.1), true);
            match opts.collision_reply {
                CollisionReply::Error => Some("error".into()),
                CollisionReply::Silent => None,
                CollisionReply::Ok => ok,
            }
        }
        ("cw" | "ccw", Some(d)) if (1..=360).contains(&d) => {
            let turn = if word == "cw" { -d } else { d } as f32;
            let yaw_deg = (b.pose.yaw_deg + turn + 540.0).rem_euclid(360.0) - 180.0;
            let to = BodyPose { yaw_deg, ..b.pose };
            b.fly_to(
                to,
                turn,
                (turn.abs() / opts.turn_dps.max(1.0)).max(0.2),
                false,
            );
            l.executed.push(text.into());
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
        (w, _) if moves.contains(&w) => Some("out of range".into()),
        _ => Some(format!("unknown command: {text}")),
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
