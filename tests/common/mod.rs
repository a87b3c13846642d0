//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod mesh;

use navrl::model::AlexNetDuel;

/// Every weight tensor in layer order: 5 convs, then (fc_a, fc_v) for fc6..fc10.
pub fn weights(m: &AlexNetDuel) -> Vec<Vec<f32>> {
    m.weight_values()
}

/// The longest a test waits for an event that is coming before it takes the wait for a hang:
/// a guard against hanging, never a claim about how fast anything is.
pub const PATIENCE: std::time::Duration = std::time::Duration::from_secs(60);

/// The stdout and stderr of a child process that must succeed (the test fails with both
/// where it does not).
pub fn succeeded(out: std::process::Output) -> (String, String) {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stdout}\n{stderr}");
    (stdout, stderr)
}

/// Says why a test, or a part of it, did not run: one line `SKIPPED <binary>::<test>:
/// <reason>`, the form CI's log lists skips by. Written to the process's stderr itself, past
/// the harness's capture, which shows nothing of a test that passes.
pub fn skip(reason: &str) {
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("main");
    say(&format!(
        "SKIPPED {}::{test}: {reason}",
        env!("CARGO_CRATE_NAME")
    ));
}

/// Writes a line to the process's stderr itself, past the harness's capture, which shows
/// nothing of a test that passes: for what a passing test must still show (what it
/// exercised, what it skipped).
pub fn say(line: &str) {
    use std::io::Write as _;
    // The harness may have printed `test <name> ... ` without its newline yet.
    let _ = std::io::stderr()
        .lock()
        .write_all(format!("\n{line}\n").as_bytes());
}

/// A test's name as the harness takes it with `--exact`, for a test that reruns its own
/// binary: the path of its module (`module_path!()`) after the crate's name, then the test.
pub fn test_name(module_path: &str, test: &str) -> String {
    match module_path.split_once("::") {
        Some((_, module)) => format!("{module}::{test}"),
        None => test.to_string(),
    }
}

/// Polls `done` until it holds and returns how long that took; fails the test, saying
/// `what` did not happen, once `limit` has passed.
pub fn eventually(
    limit: std::time::Duration,
    what: &str,
    mut done: impl FnMut() -> bool,
) -> std::time::Duration {
    let t0 = std::time::Instant::now();
    while !done() {
        assert!(t0.elapsed() < limit, "{what}: not within {limit:?}");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    t0.elapsed()
}

/// A run's `state.json`, once it has one.
pub fn state(run: &std::path::Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(run.join("state.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// Runs `cmd` to its end and fails the test, with the command's stderr, unless it succeeds.
pub fn run_ok(cmd: &mut std::process::Command) -> std::process::Output {
    let out = cmd.output().expect("the command starts");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Polls a run's `state.json` until its step reaches `step` (within 240 s), so a test can
/// interrupt the run after a checkpoint.
pub fn wait_for_step(run: &std::path::Path, step: u64) {
    let t0 = std::time::Instant::now();
    while state(run).and_then(|s| s["step"].as_u64()).unwrap_or(0) < step {
        assert!(t0.elapsed().as_secs() < 240, "no checkpoint within 240 s");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

/// Share of RGB pixels where some channel differs by more than `tol`.
pub fn mismatch(a: &[u8], b: &[u8], tol: u8) -> f32 {
    let bad = a
        .chunks(3)
        .zip(b.chunks(3))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > tol))
        .count();
    bad as f32 / (a.len() / 3) as f32
}

/// A free loopback UDP port, taken below the kernel's ephemeral range (32768-60999) so that
/// no socket bound to port 0 (a client's, an emulator's) can take it between this check and
/// the test's own bind; an atomic counter keeps this binary's tests apart, the process id
/// keeps concurrent test processes apart.
pub fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    const LOW: u32 = 20_000;
    const SPAN: u32 = 12_000;
    static NEXT: AtomicU32 = AtomicU32::new(u32::MAX);
    let _ = NEXT.compare_exchange(
        u32::MAX,
        (std::process::id() * 97) % SPAN,
        Ordering::SeqCst,
        Ordering::SeqCst,
    );
    for _ in 0..SPAN {
        let port = (LOW + NEXT.fetch_add(1, Ordering::SeqCst) % SPAN) as u16;
        if std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok() {
            return port;
        }
    }
    panic!("no free loopback port in {LOW}..{}", LOW + SPAN)
}

/// The moves an emulated drone executed: everything but takeoff and land.
pub fn moves(executed: &[String]) -> Vec<&String> {
    executed
        .iter()
        .filter(|c| *c != "takeoff" && *c != "land")
        .collect()
}

/// An emulator world where every forward move hits a wall 10 cm ahead; turns and the other
/// moves fly freely over the flat floor (whose picture it shows).
pub struct WallAhead;

impl navrl::tello::fake::FakeWorld for WallAhead {
    fn start(&mut self) -> navrl::tello::fake::BodyPose {
        navrl::tello::fake::BodyPose::default()
    }

    fn fly(
        &mut self,
        from: navrl::tello::fake::BodyPose,
        forward_m: f32,
        left_m: f32,
        up_m: f32,
    ) -> (navrl::tello::fake::BodyPose, bool) {
        if forward_m > 0.0 {
            return (from.moved(forward_m.min(0.1), 0.0, 0.0), true);
        }
        navrl::tello::fake::FlatWorld.fly(from, forward_m, left_m, up_m)
    }

    fn render(
        &mut self,
        pose: navrl::tello::fake::BodyPose,
        width: u32,
        height: u32,
    ) -> anyhow::Result<Vec<u8>> {
        navrl::tello::fake::FlatWorld.render(pose, width, height)
    }
}

/// A hover sample as a Tello sends it (SDK 1.3): level, still, 80 cm up, motors on.
pub const HOVER_STATE: &str = "pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:60;temph:63;tof:80;h:80;bat:87;baro:12.5;time:20;agx:0.00;agy:0.00;agz:-1000.00;\r\n";
/// A crash sample: tipped 45 degrees, on the floor, motors off.
pub const CRASH_STATE: &str = "pitch:45;roll:45;yaw:0;vgx:0;vgy:0;vgz:0;templ:60;temph:63;tof:10;h:0;bat:87;baro:12.5;time:0;agx:700.00;agy:700.00;agz:-300.00;\r\n";

/// Another host on the drone's network (127.0.0.2 on loopback) forging datagrams to `to` at
/// 20 Hz until dropped.
pub struct Forger {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<u64>>,
}

impl Forger {
    pub fn start(to: std::net::SocketAddr, line: &'static str) -> Forger {
        let sock = std::net::UdpSocket::bind("127.0.0.2:0").expect("127.0.0.2 is loopback");
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut sent = 0;
            while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                if sock.send_to(line.as_bytes(), to).is_ok() {
                    sent += 1;
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            sent
        });
        Forger {
            stop,
            thread: Some(thread),
        }
    }

    /// Stops forging; returns how many datagrams went out.
    pub fn stop(mut self) -> u64 {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread.take().map_or(0, |t| t.join().unwrap_or(0))
    }
}

impl Drop for Forger {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}
