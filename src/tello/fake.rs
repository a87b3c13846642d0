//! A Tello emulator on loopback that speaks the SDK: it answers commands, streams state at
//! 10 Hz, keeps the 15-second auto-land, and can misbehave (drop replies, add latency, go
//! silent after N commands). Tests fly against it; it never sends beyond the given addresses.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

#[derive(Debug, Clone)]
pub struct FakeOptions {
    /// Fraction of replies never sent.
    pub drop_replies: f64,
    pub latency: Duration,
    /// Stop answering (and streaming state) after this many commands.
    pub silent_after: Option<usize>,
    /// Metres per second of simulated moves (while moving, the state shows speed).
    pub speed_mps: f32,
    pub seed: u64,
}

impl Default for FakeOptions {
    fn default() -> Self {
        FakeOptions {
            drop_replies: 0.0,
            latency: Duration::ZERO,
            silent_after: None,
            speed_mps: 2.0,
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
}

#[derive(Debug, Clone, Copy, Default)]
struct Body {
    x_cm: f32,
    y_cm: f32,
    h_cm: i32,
    yaw: i32,
    moving_until: Option<Instant>,
    last_command: Option<Instant>,
}

pub struct FakeTello {
    pub addr: SocketAddr,
    pub log: Arc<Mutex<FakeLog>>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl FakeTello {
    /// Listens on 127.0.0.1 (any free port) and streams state to `state_to`.
    pub fn start(state_to: SocketAddr, opts: FakeOptions) -> Result<FakeTello> {
        let sock = UdpSocket::bind("127.0.0.1:0").context("binding the fake drone")?;
        sock.set_read_timeout(Some(Duration::from_millis(50)))?;
        let addr = sock.local_addr()?;
        let log: Arc<Mutex<FakeLog>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let body = Arc::new(Mutex::new(Body::default()));
        let silent = Arc::new(AtomicBool::new(false));
        let mut threads = vec![];
        {
            let (log, stop, body, silent, opts) = (
                log.clone(),
                stop.clone(),
                body.clone(),
                silent.clone(),
                opts.clone(),
            );
            threads.push(std::thread::spawn(move || {
                let mut rng = StdRng::seed_from_u64(opts.seed);
                let mut buf = [0u8; 512];
                let mut count = 0usize;
                while !stop.load(Ordering::Relaxed) {
                    let Ok((n, from)) = sock.recv_from(&mut buf) else {
                        continue;
                    };
                    let text = String::from_utf8_lossy(&buf[..n]).trim().to_string();
                    count += 1;
                    if opts.silent_after.is_some_and(|k| count > k) {
                        silent.store(true, Ordering::Relaxed);
                        continue;
                    }
                    let reply = {
                        let (mut l, mut b) = match (log.lock(), body.lock()) {
                            (Ok(l), Ok(b)) => (l, b),
                            _ => return,
                        };
                        l.received.push(text.clone());
                        b.last_command = Some(Instant::now());
                        apply(&text, &mut b, &mut l, opts.speed_mps)
                    };
                    if let Some(r) = reply {
                        if rng.random::<f64>() >= opts.drop_replies {
                            std::thread::sleep(opts.latency);
                            let _ = sock.send_to(r.as_bytes(), from);
                        }
                    }
                }
            }));
        }
        {
            let (stop, body, log) = (stop.clone(), body.clone(), log.clone());
            let out = UdpSocket::bind("127.0.0.1:0").context("binding the fake state sender")?;
            threads.push(std::thread::spawn(move || {
                let t0 = Instant::now();
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(100));
                    if silent.load(Ordering::Relaxed) {
                        continue;
                    }
                    let line = {
                        let (Ok(mut b), Ok(mut l)) = (body.lock(), log.lock()) else { return };
                        if l.flying && b.last_command.is_some_and(|t| t.elapsed() > Duration::from_secs(15)) {
                            l.flying = false;
                            l.auto_landed = true;
                            b.h_cm = 0;
                        }
                        let v = if b.moving_until.is_some_and(|t| Instant::now() < t) { 5 } else { 0 };
                        format!(
                            "mid:-1;x:{:.0};y:{:.0};z:-100;mpry:0,0,0;pitch:0;roll:0;yaw:{};vgx:{v};vgy:0;vgz:0;templ:62;temph:65;tof:{};h:{};bat:87;baro:190.37;time:{};agx:0.00;agy:0.00;agz:-1000.00;\r\n",
                            b.x_cm, b.y_cm, b.yaw, b.h_cm + 10, b.h_cm, t0.elapsed().as_secs()
                        )
                    };
                    let _ = out.send_to(line.as_bytes(), state_to);
                }
            }));
        }
        Ok(FakeTello {
            addr,
            log,
            stop,
            threads,
        })
    }

    pub fn log(&self) -> FakeLog {
        self.log.lock().map(|l| l.clone()).unwrap_or_default()
    }
}

/// Applies one command to the emulated drone; returns the reply (None for `rc`).
fn apply(text: &str, b: &mut Body, l: &mut FakeLog, speed: f32) -> Option<String> {
    let mut parts = text.split_whitespace();
    let word = parts.next().unwrap_or("");
    let arg: Option<i32> = parts.next().and_then(|v| v.parse().ok());
    let moving = |b: &mut Body, cm: f32| {
        b.moving_until =
            Some(Instant::now() + Duration::from_secs_f32((cm / 100.0 / speed).max(0.2)))
    };
    let ok = Some("ok".to_string());
    match (word, arg) {
        ("command", _) | ("streamon", _) | ("streamoff", _) => ok,
        ("takeoff", _) => {
            l.flying = true;
            b.h_cm = 80;
            l.executed.push(text.into());
            moving(b, 80.0);
            ok
        }
        ("land", _) | ("emergency", _) => {
            l.flying = false;
            b.h_cm = 0;
            l.executed.push(text.into());
            ok
        }
        ("forward" | "back" | "left" | "right" | "up" | "down", Some(cm))
            if (20..=500).contains(&cm) && l.flying =>
        {
            let yaw = (b.yaw as f32).to_radians();
            let (dx, dy) = match word {
                "forward" => (yaw.cos(), yaw.sin()),
                "back" => (-yaw.cos(), -yaw.sin()),
                "left" => (-yaw.sin(), yaw.cos()),
                "right" => (yaw.sin(), -yaw.cos()),
                _ => (0.0, 0.0),
            };
            b.x_cm += dx * cm as f32;
            b.y_cm += dy * cm as f32;
            b.h_cm += match word {
                "up" => cm,
                "down" => -cm,
                _ => 0,
            };
            l.executed.push(text.into());
            moving(b, cm as f32);
            ok
        }
        ("cw" | "ccw", Some(d)) if (1..=360).contains(&d) && l.flying => {
            b.yaw = (b.yaw + if word == "cw" { d } else { -d } + 540) % 360 - 180;
            l.executed.push(text.into());
            moving(b, 30.0);
            ok
        }
        ("rc", _) => None,
        ("battery?", _) => Some("87".into()),
        ("height?", _) => Some(format!("{}dm", b.h_cm / 10)),
        ("tof?", _) => Some(format!("{}mm", b.h_cm * 10 + 100)),
        ("time?", _) => Some("11s".into()),
        ("temp?", _) => Some("85~88C".into()),
        _ => Some("error Not joystick".into()),
    }
}

impl Drop for FakeTello {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
