//! A UDP client for the Tello SDK that never hangs and never flies a move twice: every reply
//! wait has a timeout; a move whose reply is lost is resent only if the state stream shows it
//! did not happen; `rc` is never waited on; `emergency` never blocks; a keepalive query keeps
//! the drone from its 15-second auto-land while the caller thinks.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use super::protocol::{parse_reply, Command, ProtocolError, Query, Reply};
use super::state::{parse_state, TelloState};

#[derive(Debug, Clone)]
pub struct TelloConfig {
    /// The drone's command address; the real drone is 192.168.10.1:8889.
    pub drone: SocketAddr,
    /// Local address for commands (port 0 = any free port; the drone answers the sender).
    pub local: SocketAddr,
    /// Local address where the drone's state stream arrives (8890 on a real drone).
    pub state: SocketAddr,
    /// How long to wait for a reply to a query or mode command.
    pub reply_timeout: Duration,
    /// How long a move may take before its reply counts as lost.
    pub move_timeout: Duration,
    pub retries: u32,
    /// Send a query when no command went out for this long (the drone lands after 15 s).
    pub keepalive: Duration,
    /// No state sample for this long means the link is lost.
    pub link_timeout: Duration,
}

impl Default for TelloConfig {
    fn default() -> Self {
        TelloConfig {
            drone: "192.168.10.1:8889".parse().expect("valid address"),
            local: "0.0.0.0:0".parse().expect("valid address"),
            state: "0.0.0.0:8890".parse().expect("valid address"),
            reply_timeout: Duration::from_millis(1500),
            move_timeout: Duration::from_secs(8),
            retries: 3,
            keepalive: Duration::from_secs(5),
            link_timeout: Duration::from_millis(1500),
        }
    }
}

struct Shared {
    socket: UdpSocket,
    /// Log lines are stamped with seconds since this instant.
    epoch: Instant,
    /// Raw state samples, stamped, until taken for the flight log.
    state_lines: Mutex<Vec<String>>,
    last_sent: Mutex<Instant>,
    state: Mutex<Option<TelloState>>,
    /// When a state sample last showed motion (speed, or a change of height or heading).
    last_motion: Mutex<Option<Instant>>,
    stop: AtomicBool,
    /// One exchange (send + its reply) at a time: the keepalive never steals a reply.
    exchange: Mutex<()>,
}

pub struct Tello {
    cfg: TelloConfig,
    shared: Arc<Shared>,
    threads: Vec<std::thread::JoinHandle<()>>,
    /// Every command sent and reply got, for the flight log.
    pub log: Arc<Mutex<Vec<String>>>,
}

impl Tello {
    /// Binds the sockets, starts the state listener and the keepalive, and enters SDK mode.
    pub fn connect(cfg: TelloConfig) -> Result<Tello> {
        let socket = UdpSocket::bind(cfg.local)
            .with_context(|| format!("cannot bind the command socket {}", cfg.local))?;
        let state_socket = UdpSocket::bind(cfg.state)
            .with_context(|| format!("cannot bind the state socket {}", cfg.state))?;
        state_socket.set_read_timeout(Some(Duration::from_millis(200)))?;
        let shared = Arc::new(Shared {
            socket,
            epoch: Instant::now(),
            state_lines: Mutex::default(),
            last_sent: Mutex::new(Instant::now()),
            state: Mutex::new(None),
            last_motion: Mutex::new(None),
            stop: AtomicBool::new(false),
            exchange: Mutex::new(()),
        });
        let log: Arc<Mutex<Vec<String>>> = Arc::default();
        let mut threads = vec![];
        let s = shared.clone();
        threads.push(std::thread::spawn(move || {
            let mut buf = [0u8; 1024];
            while !s.stop.load(Ordering::Relaxed) {
                if let Ok((n, _)) = state_socket.recv_from(&mut buf) {
                    if let Ok(mut lines) = s.state_lines.lock() {
                        // Bounded, for a caller that never takes the log.
                        if lines.len() < 100_000 {
                            let raw = String::from_utf8_lossy(&buf[..n]);
                            lines.push(stamp(s.epoch, raw.trim_end()));
                        }
                    }
                    if let Some(st) = parse_state(&buf[..n]) {
                        if let Ok(mut g) = s.state.lock() {
                            if moving(g.as_ref(), &st) {
                                if let Ok(mut m) = s.last_motion.lock() {
                                    *m = Some(st.received);
                                }
                            }
                            *g = Some(st);
                        }
                    }
                }
            }
        }));
        let mut tello = Tello {
            cfg,
            shared,
            threads,
            log,
        };
        let (s, cfg2, log2) = (tello.shared.clone(), tello.cfg.clone(), tello.log.clone());
        tello.threads.push(std::thread::spawn(move || {
            while !s.stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(100));
                let idle = s.last_sent.lock().map(|t| t.elapsed()).unwrap_or_default();
                if idle >= cfg2.keepalive {
                    let _ = exchange(
                        &s,
                        &cfg2,
                        &log2,
                        &Command::Read(Query::Battery),
                        cfg2.reply_timeout,
                    );
                }
            }
        }));
        let mut last_err = None;
        for _ in 0..=tello.cfg.retries {
            match tello.send(Command::Sdk) {
                Ok(_) => return Ok(tello),
                Err(e) => last_err = Some(e),
            }
        }
        Err(last_err.expect("at least one try")).context(format!(
            "the drone at {} does not answer \"command\"",
            tello.cfg.drone
        ))
    }

    /// The newest state sample.
    pub fn state(&self) -> Option<TelloState> {
        self.shared.state.lock().ok().and_then(|g| g.clone())
    }

    /// Time since the last state sample (None before the first).
    pub fn link_age(&self) -> Option<Duration> {
        self.state().map(|s| s.received.elapsed())
    }

    pub fn link_lost(&self) -> bool {
        self.link_age().is_none_or(|a| a > self.cfg.link_timeout)
    }

    /// Sends a command and waits for its reply, with the safe retry rules.
    pub fn send(&self, cmd: Command) -> Result<Reply> {
        let wire = cmd.to_wire()?;
        if !cmd.expects_reply() || cmd == Command::Emergency {
            self.shared
                .socket
                .send_to(wire.as_bytes(), self.cfg.drone)
                .context("sending")?;
            self.note(format!("> {wire}"));
            return Ok(Reply::Ok);
        }
        let timeout = if cmd.is_motion() {
            self.cfg.move_timeout
        } else {
            self.cfg.reply_timeout
        };
        for attempt in 0..=self.cfg.retries {
            let sent = Instant::now();
            match exchange(&self.shared, &self.cfg, &self.log, &cmd, timeout) {
                Ok(r) => return Ok(r),
                Err(e) if e.downcast_ref::<ProtocolError>().is_some() => return Err(e),
                Err(_) if cmd.is_motion() && self.moved_after(sent) => {
                    // The reply was lost but the state shows the move: do not fly it twice.
                    self.note(format!(
                        "! reply to {wire} lost; the state stream shows it was done"
                    ));
                    return Ok(Reply::Ok);
                }
                Err(e) => {
                    tracing::warn!("no reply to {wire} (attempt {}): {e:#}", attempt + 1);
                }
            }
        }
        bail!(
            "the drone did not answer {wire:?} after {} tries",
            self.cfg.retries + 1
        )
    }

    /// Motors off now; does not wait for anything.
    pub fn emergency(&self) {
        let _ = self.shared.socket.send_to(b"emergency", self.cfg.drone);
        self.note("> emergency".into());
    }

    fn moved_after(&self, t: Instant) -> bool {
        self.shared
            .last_motion
            .lock()
            .ok()
            .and_then(|m| *m)
            .is_some_and(|m| m > t)
    }

    fn note(&self, line: String) {
        if let Ok(mut l) = self.log.lock() {
            l.push(stamp(self.shared.epoch, &line));
        }
    }

    /// Takes the command lines and the state samples logged since the last call.
    pub fn take_log(&self) -> (Vec<String>, Vec<String>) {
        fn take(m: &Mutex<Vec<String>>) -> Vec<String> {
            m.lock()
                .map(|mut v| std::mem::take(&mut *v))
                .unwrap_or_default()
        }
        (take(&self.log), take(&self.shared.state_lines))
    }
}

fn stamp(epoch: Instant, line: &str) -> String {
    format!("{:10.3} {line}", epoch.elapsed().as_secs_f64())
}

/// Does a sample show motion: speed, or a change of height or heading since the last one?
fn moving(prev: Option<&TelloState>, s: &TelloState) -> bool {
    s.vgx != 0 || s.vgy != 0 || s.vgz != 0 || prev.is_some_and(|p| p.h != s.h || p.yaw != s.yaw)
}

/// One send and the wait for its reply; stale replies of earlier commands are drained first.
fn exchange(
    s: &Shared,
    cfg: &TelloConfig,
    log: &Mutex<Vec<String>>,
    cmd: &Command,
    timeout: Duration,
) -> Result<Reply> {
    let _guard = s
        .exchange
        .lock()
        .map_err(|_| anyhow::anyhow!("command lock poisoned"))?;
    let wire = cmd.to_wire()?;
    let mut buf = [0u8; 2048];
    s.socket.set_nonblocking(true)?;
    while s.socket.recv_from(&mut buf).is_ok() {}
    s.socket.set_nonblocking(false)?;
    s.socket
        .send_to(wire.as_bytes(), cfg.drone)
        .context("sending")?;
    if let Ok(mut t) = s.last_sent.lock() {
        *t = Instant::now();
    }
    if let Ok(mut l) = log.lock() {
        l.push(stamp(s.epoch, &format!("> {wire}")));
    }
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            bail!("timed out after {timeout:?}");
        }
        s.socket.set_read_timeout(Some(left))?;
        match s.socket.recv_from(&mut buf) {
            Ok((n, from)) if from == cfg.drone => {
                if let Ok(mut l) = log.lock() {
                    let reply = String::from_utf8_lossy(&buf[..n]);
                    l.push(stamp(s.epoch, &format!("< {}", reply.trim())));
                }
                return Ok(parse_reply(&buf[..n])?);
            }
            Ok(_) => continue,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                bail!("timed out after {timeout:?}")
            }
            Err(e) => return Err(e).context("receiving"),
        }
    }
}

impl Drop for Tello {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
