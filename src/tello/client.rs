//! A UDP client for the Tello SDK that never hangs and never flies a move twice. Every wait
//! is bounded by its timeout and, once the state stream has been heard, by the link timeout:
//! a drone whose state goes quiet is given up on, not waited for. A move is decided from the
//! reply and the state stream together ([`super::motion`]): it is done as soon as the stream
//! shows it settled, even with its reply lost; it is resent only when fresh samples show it
//! never started; with no fresh samples there is no resend (a one-way fade still executes
//! what it hears). `rc` is never waited on; `emergency` never blocks; `land` is sent even on a
//! lost link; a keepalive query keeps the drone from its 15-second auto-land while the caller
//! thinks.

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use super::motion::{evidence, Answer, Evidence, Expect, MoveOutcome};
use super::protocol::{parse_reply, Command, ProtocolError, Query, Reply};
use super::sender::SenderFilter;
use super::state::{parse_state, TelloState};

#[derive(Debug, Clone)]
pub struct TelloConfig {
    /// The drone's command address; the real drone is 192.168.10.1:8889.
    pub drone: SocketAddr,
    /// Local address for commands (port 0 = any free port; the drone answers the sender).
    pub local: SocketAddr,
    /// Local address where the drone's state stream arrives (8890 on a real drone). Only
    /// samples sent from `drone`'s IP address are used.
    pub state: SocketAddr,
    /// How long to wait for a reply to a query or mode command; also how long fresh state
    /// samples must show no motion before a move counts as never received.
    pub reply_timeout: Duration,
    /// How long a move may take before its reply counts as lost.
    pub move_timeout: Duration,
    pub retries: u32,
    /// Send a query when no command went out for this long (the drone lands after 15 s).
    pub keepalive: Duration,
    /// No state sample for this long means the link is lost; it bounds every wait.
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

/// The state stream went quiet: no sample for this long. Callers tell it from other errors
/// with `downcast_ref`; nothing is resent once it is seen.
#[derive(Debug, thiserror::Error)]
#[error("link lost: no state from the drone for {:.1} s", .0.as_secs_f64())]
pub struct LinkLost(pub Duration);

/// Recent state samples kept for the move decisions: 30 s at 10 Hz.
const SAMPLE_HISTORY: usize = 300;
/// How often a wait looks at the state stream.
const WATCH_SLICE: Duration = Duration::from_millis(20);
/// The longest wait for the stream to settle after an error reply.
const SETTLE_LIMIT: Duration = Duration::from_secs(2);

struct Shared {
    socket: UdpSocket,
    /// Log lines are stamped with seconds since this instant.
    epoch: Instant,
    /// Raw state samples, stamped, until taken for the flight log.
    state_lines: Mutex<Vec<String>>,
    last_sent: Mutex<Instant>,
    /// Parsed samples, oldest first, the newest at the back.
    samples: Mutex<VecDeque<TelloState>>,
    link_timeout: Duration,
    stop: AtomicBool,
    /// One exchange (send + its reply) at a time: the keepalive never steals a reply.
    exchange: Mutex<()>,
    /// State datagrams and command replies from other senders than the drone, refused.
    foreign: Arc<AtomicU64>,
}

impl Shared {
    fn newest(&self) -> Option<TelloState> {
        self.samples.lock().ok().and_then(|q| q.back().cloned())
    }

    /// Samples received after `t`, oldest first.
    fn since(&self, t: Instant) -> Vec<TelloState> {
        self.samples
            .lock()
            .map(|q| q.iter().filter(|s| s.received > t).cloned().collect())
            .unwrap_or_default()
    }

    /// How long the stream has been quiet, once it has been heard and is quiet too long.
    fn stale(&self) -> Option<Duration> {
        let age = self.newest()?.received.elapsed();
        (age > self.link_timeout).then_some(age)
    }
}

pub struct Tello {
    cfg: TelloConfig,
    shared: Arc<Shared>,
    threads: Vec<std::thread::JoinHandle<()>>,
    /// Every command sent and reply got, for the flight log.
    pub log: Arc<Mutex<Vec<String>>>,
}

/// What a wait for a reply ended with.
enum Waited<T> {
    Reply(Result<Reply, ProtocolError>),
    /// The watch over the state stream decided first.
    Watch(T),
    TimedOut,
}

/// What the state stream decided during a move's wait.
enum Watch {
    Done,
    NotStarted,
    LinkLost(Duration),
}

impl Tello {
    /// Binds the sockets, starts the state listener and the keepalive, and enters SDK mode.
    pub fn connect(cfg: TelloConfig) -> Result<Tello> {
        let socket = UdpSocket::bind(cfg.local)
            .with_context(|| format!("cannot bind the command socket {}", cfg.local))?;
        let state_socket = UdpSocket::bind(cfg.state)
            .with_context(|| format!("cannot bind the state socket {}", cfg.state))?;
        state_socket.set_read_timeout(Some(Duration::from_millis(200)))?;
        let mut senders = SenderFilter::new(cfg.drone.ip(), "state");
        let shared = Arc::new(Shared {
            socket,
            epoch: Instant::now(),
            state_lines: Mutex::default(),
            last_sent: Mutex::new(Instant::now()),
            samples: Mutex::default(),
            link_timeout: cfg.link_timeout,
            stop: AtomicBool::new(false),
            exchange: Mutex::new(()),
            foreign: senders.counter(),
        });
        let log: Arc<Mutex<Vec<String>>> = Arc::default();
        let mut threads = vec![];
        let s = shared.clone();
        threads.push(std::thread::spawn(move || {
            let mut buf = [0u8; 1024];
            while !s.stop.load(Ordering::Relaxed) {
                if let Ok((n, from)) = state_socket.recv_from(&mut buf) {
                    // A forged sample must decide no move, no crash and no link liveness.
                    if !senders.accept(from) {
                        continue;
                    }
                    if let Ok(mut lines) = s.state_lines.lock() {
                        // Bounded, for a caller that never takes the log.
                        if lines.len() < 100_000 {
                            let raw = String::from_utf8_lossy(&buf[..n]);
                            lines.push(stamp(s.epoch, raw.trim_end()));
                        }
                    }
                    if let Some(st) = parse_state(&buf[..n]) {
                        if let Ok(mut q) = s.samples.lock() {
                            if q.len() >= SAMPLE_HISTORY {
                                q.pop_front();
                            }
                            q.push_back(st);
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
            let wire = Command::Read(Query::Battery).to_wire().unwrap_or_default();
            while !s.stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(100));
                let idle = s.last_sent.lock().map(|t| t.elapsed()).unwrap_or_default();
                // On a lost link a keepalive would only hold the exchange lock from `land`.
                if idle >= cfg2.keepalive && s.stale().is_none() {
                    let _ = exchange(&s, &cfg2, &log2, &wire, cfg2.reply_timeout, || s.stale());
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
        self.shared.newest()
    }

    /// Datagrams refused because another sender than the drone sent them (state samples and
    /// command replies).
    pub fn foreign_datagrams(&self) -> u64 {
        self.shared.foreign.load(Ordering::Relaxed)
    }

    /// Time since the last state sample (None before the first).
    pub fn link_age(&self) -> Option<Duration> {
        self.state().map(|s| s.received.elapsed())
    }

    /// No state sample yet, or none for the link timeout.
    pub fn link_lost(&self) -> bool {
        self.link_age().is_none_or(|a| a > self.cfg.link_timeout)
    }

    /// Whether the newest fresh state sample shows the drone on the ground (None: no fresh
    /// state to tell).
    pub fn on_ground(&self) -> Option<bool> {
        self.state().filter(|_| !self.link_lost()).map(|s| s.h <= 0)
    }

    /// Waits (at most the move timeout, less on a lost link) for the state stream to show the
    /// drone on the ground.
    pub fn wait_on_ground(&self) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < self.cfg.move_timeout && self.shared.stale().is_none() {
            if self.on_ground() == Some(true) {
                return true;
            }
            std::thread::sleep(WATCH_SLICE);
        }
        false
    }

    /// Sends a command and waits for its reply, with the safe retry rules. A move whose reply
    /// was lost but which the state stream shows done answers `Ok`.
    pub fn send(&self, cmd: Command) -> Result<Reply> {
        let wire = cmd.to_wire()?;
        if !cmd.expects_reply() || cmd == Command::Emergency {
            self.send_blind(&wire)?;
            return Ok(Reply::Ok);
        }
        if cmd.is_motion() {
            let o = self.fly_move(cmd)?;
            return match o.answer {
                Answer::Ok | Answer::Lost => Ok(Reply::Ok),
                Answer::Error(t) => Err(ProtocolError::Drone(t).into()),
            };
        }
        for attempt in 0..=self.cfg.retries {
            match exchange(
                &self.shared,
                &self.cfg,
                &self.log,
                &wire,
                self.cfg.reply_timeout,
                || self.shared.stale(),
            )? {
                Waited::Reply(r) => return Ok(r?),
                Waited::Watch(age) => {
                    return Err(LinkLost(age))
                        .with_context(|| format!("the drone did not answer {wire:?}"))
                }
                Waited::TimedOut => {
                    tracing::warn!("no reply to {wire} (attempt {})", attempt + 1);
                }
            }
        }
        bail!(
            "the drone did not answer {wire:?} after {} tries",
            self.cfg.retries + 1
        )
    }

    /// Flies a move (or takes off, or lands) and says how it went: the answer, what the state
    /// stream showed, how often it was sent. Errors: a lost link ([`LinkLost`]), a bad reply,
    /// a move that fresh state shows was never executed after every try.
    pub fn fly_move(&self, cmd: Command) -> Result<MoveOutcome> {
        let expect = Expect::of(&cmd).with_context(|| format!("{cmd} is not a move"))?;
        let wire = cmd.to_wire()?;
        if let Some(age) = self.shared.stale() {
            if cmd == Command::Land {
                // Landing is always safe to ask for: a one-way fade still hears it.
                self.send_blind(&wire)?;
            }
            return Err(LinkLost(age)).with_context(|| format!("flying {wire:?}"));
        }
        let before = self.state();
        for sends in 1..=self.cfg.retries + 1 {
            let sent = Instant::now();
            let watched = exchange(
                &self.shared,
                &self.cfg,
                &self.log,
                &wire,
                self.cfg.move_timeout,
                || self.watch(expect, before.as_ref(), sent),
            )?;
            let answer = match watched {
                Waited::Reply(Ok(_)) => Answer::Ok,
                Waited::Reply(Err(ProtocolError::Drone(t))) => Answer::Error(t),
                Waited::Reply(Err(e)) => return Err(e.into()),
                Waited::Watch(Watch::LinkLost(age)) => {
                    return Err(LinkLost(age)).with_context(|| format!("flying {wire:?}"))
                }
                Waited::Watch(Watch::Done) => {
                    self.note(format!(
                        "! reply to {wire} lost; the state stream shows it done"
                    ));
                    Answer::Lost
                }
                Waited::Watch(Watch::NotStarted) => {
                    self.note(format!("! {wire} not executed: the state shows no motion"));
                    tracing::warn!("{wire} was not executed (send {sends}); sending it again");
                    continue;
                }
                Waited::TimedOut => {
                    let e = evidence(before.as_ref(), &self.shared.since(sent));
                    if e.samples == 0 {
                        bail!("no reply to {wire:?} and no state since it was sent");
                    }
                    if e.not_started(expect) {
                        tracing::warn!("{wire} was not executed (send {sends}); sending it again");
                        continue;
                    }
                    Answer::Lost
                }
            };
            let evidence = match answer {
                // A crash is told from what follows the error: wait for the stream to settle.
                Answer::Error(_) => self.settle(before.as_ref(), sent),
                _ => evidence(before.as_ref(), &self.shared.since(sent)),
            };
            return Ok(MoveOutcome {
                cmd,
                answer,
                evidence,
                sends,
            });
        }
        bail!(
            "the drone did not execute {wire:?}: {} sends, and fresh state samples showed no motion after each",
            self.cfg.retries + 1
        )
    }

    /// Motors off now; does not wait for anything.
    pub fn emergency(&self) {
        let _ = self.send_blind("emergency");
    }

    fn send_blind(&self, wire: &str) -> Result<()> {
        self.shared
            .socket
            .send_to(wire.as_bytes(), self.cfg.drone)
            .context("sending")?;
        self.note(format!("> {wire}"));
        Ok(())
    }

    /// The state stream's verdict on a move sent at `sent`, if it has one yet.
    fn watch(&self, expect: Expect, before: Option<&TelloState>, sent: Instant) -> Option<Watch> {
        if let Some(age) = self.shared.stale() {
            return Some(Watch::LinkLost(age));
        }
        let samples = self.shared.since(sent);
        let e = evidence(before, &samples);
        if e.done(expect) {
            return Some(Watch::Done);
        }
        // Fresh samples over a whole reply timeout and no motion: the command was lost on
        // its way (a real drone starts a move within a few hundred ms; its motors take
        // longer to lift it off the ground).
        let spin_up = if expect == Expect::TakeOff { 3 } else { 1 };
        let window = sent + self.cfg.reply_timeout * spin_up;
        let spans = samples.last().is_some_and(|s| s.received > window);
        (e.not_started(expect) && spans).then_some(Watch::NotStarted)
    }

    /// Waits (bounded) until the stream is quiet after a move sent at `sent`.
    fn settle(&self, before: Option<&TelloState>, sent: Instant) -> Evidence {
        let t0 = Instant::now();
        loop {
            let e = evidence(before, &self.shared.since(sent));
            if e.quiet || t0.elapsed() > SETTLE_LIMIT || self.shared.stale().is_some() {
                return e;
            }
            std::thread::sleep(WATCH_SLICE);
        }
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

/// One send and the wait for its reply (stale replies of earlier commands are drained first),
/// looking at `watch` every few milliseconds: its verdict ends the wait.
fn exchange<T>(
    s: &Shared,
    cfg: &TelloConfig,
    log: &Mutex<Vec<String>>,
    wire: &str,
    timeout: Duration,
    mut watch: impl FnMut() -> Option<T>,
) -> Result<Waited<T>> {
    let _guard = s
        .exchange
        .lock()
        .map_err(|_| anyhow::anyhow!("command lock poisoned"))?;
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
            return Ok(Waited::TimedOut);
        }
        s.socket.set_read_timeout(Some(left.min(WATCH_SLICE)))?;
        match s.socket.recv_from(&mut buf) {
            Ok((n, from)) if from == cfg.drone => {
                if let Ok(mut l) = log.lock() {
                    let reply = String::from_utf8_lossy(&buf[..n]);
                    l.push(stamp(s.epoch, &format!("< {}", reply.trim())));
                }
                return Ok(Waited::Reply(parse_reply(&buf[..n])));
            }
            Ok(_) => {
                s.foreign.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if let Some(v) = watch() {
                    return Ok(Waited::Watch(v));
                }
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
