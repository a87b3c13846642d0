//! `navrl fly --tello` against the emulated Tello on loopback: a full flight through a
//! simulator environment, Ctrl-C, a drone that goes silent, a one-way link fade, low battery,
//! maximum time, a panic in the loop (each must end in `land`), collisions answered the ways a
//! real drone answers them (each a crash, the flight going on or ending with the drone down),
//! lost replies, and last2 fine-tuning in flight with an operator taking over.

use std::io::BufRead as _;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use navrl::config::Config;
use navrl::fly::{self, FlightSummary, FlyArgs, SimWorld, StopReason};
use navrl::model::{self, AlexNetDuel, TrainType};
use navrl::tello::fake::{CollisionReply, FakeLog, FakeOptions, FakeTello};

use crate::common::{
    eventually, free_port, moves, weights, Forger, WallAhead, CRASH_STATE, HOVER_STATE, PATIENCE,
};

/// The real drone's move and reply timeouts (the test preset's are shorter): no fault may
/// wait them out.
const REAL_MOVE_TIMEOUT_MS: u64 = 8000;
const REAL_REPLY_TIMEOUT_MS: u64 = 1500;

fn real_timeouts() -> [String; 4] {
    [
        "--set".into(),
        format!("fly.move_timeout_ms={REAL_MOVE_TIMEOUT_MS}"),
        "--set".into(),
        format!("fly.reply_timeout_ms={REAL_REPLY_TIMEOUT_MS}"),
    ]
}

const BIN: &str = env!("CARGO_BIN_EXE_navrl");

fn tello_cfg(extra: &[String]) -> Config {
    let mut o = vec![
        "actions.kind=tello".to_string(),
        "camera.renderer=cpu".into(),
        "fly.reply_timeout_ms=400".into(),
        "fly.move_timeout_ms=800".into(),
        "fly.link_timeout_ms=1000".into(),
    ];
    o.extend(extra.iter().cloned());
    Config::load("tiny", &o).unwrap()
}

/// A seeded 3-action tiny network, as `train-meta --set actions.kind=tello` would write.
fn checkpoint(dir: &Path, cfg: &Config) -> PathBuf {
    let spec = cfg.net_spec().unwrap();
    let device = model::device_for(cfg.model.backend).unwrap();
    let m = AlexNetDuel::init(&spec, cfg.seed, &device);
    let p = dir.join("tello.safetensors");
    let h = navrl::store::header(cfg, &spec, TrainType::E2e, 0);
    model::save(&m, &h, &p).unwrap();
    p
}

struct Ports {
    state: u16,
    video: u16,
}

impl Ports {
    fn new() -> Ports {
        Ports {
            state: free_port(),
            video: free_port(),
        }
    }

    fn state_to(&self) -> SocketAddr {
        ([127, 0, 0, 1], self.state).into()
    }

    fn video_to(&self) -> SocketAddr {
        ([127, 0, 0, 1], self.video).into()
    }

    fn overrides(&self) -> Vec<String> {
        vec![
            format!("fly.state_port={}", self.state),
            format!("fly.video_port={}", self.video),
        ]
    }
}

fn fake(ports: &Ports, opts: FakeOptions) -> FakeTello {
    FakeTello::start(
        ports.state_to(),
        FakeOptions {
            video_to: Some(ports.video_to()),
            video_size: (160, 120),
            video_fps: 15.0,
            ..opts
        },
    )
    .unwrap()
}

/// `navrl fly --tello` on the tiny preset against `drone`.
fn fly_cmd(dir: &Path, drone: SocketAddr, ports: &Ports, extra: &[&str]) -> Command {
    let cfg = tello_cfg(&[]);
    let ck = checkpoint(dir, &cfg);
    let mut c = Command::new(BIN);
    c.args(["fly", "--tello", "--config", "tiny", "--checkpoint"])
        .arg(&ck)
        .args(["--drone", &drone.to_string(), "--out"])
        .arg(dir.join("fly"))
        .args([
            "--set",
            "fly.reply_timeout_ms=400",
            "--set",
            "fly.move_timeout_ms=800",
            "--set",
            "fly.link_timeout_ms=1000",
        ]);
    for o in ports.overrides() {
        c.args(["--set", &o]);
    }
    c.args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Waits for `navrl fly` to end (killing it as hung after `PATIENCE`): its output, and when it
/// was seen to end.
fn wait_bounded(mut child: Child) -> (Output, Instant) {
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > PATIENCE {
            let _ = child.kill();
            panic!("navrl fly did not finish within {PATIENCE:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let ended = Instant::now();
    (child.wait_with_output().unwrap(), ended)
}

/// A child's stdout, gathered on a thread as it comes.
fn gather(out: std::process::ChildStdout) -> (Arc<Mutex<String>>, std::thread::JoinHandle<()>) {
    let text = Arc::new(Mutex::new(String::new()));
    let to = text.clone();
    let thread = std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            let mut t = to.lock().unwrap();
            t.push_str(&line);
            t.push('\n');
        }
    });
    (text, thread)
}

#[test]
fn a_full_flight_through_a_simulated_hallway_against_navrl_fake_tello() {
    full_flight("cloud", 25);
}

/// The emulator draws a mesh world's video and flies its collisions as it does a box world's.
#[test]
fn a_full_flight_through_the_apartment_mesh_world_against_navrl_fake_tello() {
    full_flight("apartment", 12);
}

/// `navrl fly` for `steps` moves against `navrl fake-tello` flying `env`.
fn full_flight(env: &str, steps: usize) {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let port = free_port();
    let mut emulator = Command::new(BIN)
        .args([
            "fake-tello",
            "--config",
            "tiny",
            "--set",
            "camera.renderer=cpu",
        ])
        .args(["--env", env, "--port", &port.to_string(), "--instant"])
        .args(["--state-to", &ports.state_to().to_string()])
        .args(["--video-to", &ports.video_to().to_string()])
        .args(["--video-size", "160x120", "--fps", "15"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (said, reader) = gather(emulator.stdout.take().unwrap());
    // It says so once its socket is bound.
    eventually(PATIENCE, "the emulator listening", || {
        if let Some(status) = emulator.try_wait().unwrap() {
            panic!("the emulator ended ({status}): {}", said.lock().unwrap());
        }
        said.lock().unwrap().contains(" listening on ")
    });
    let drone: SocketAddr = ([127, 0, 0, 1], port).into();
    let child = fly_cmd(
        tmp.path(),
        drone,
        &ports,
        &["--max-steps", &steps.to_string()],
    )
    .spawn()
    .unwrap();
    let (out, _) = wait_bounded(child);
    // SAFETY: signalling our own child.
    unsafe { libc::kill(emulator.id() as i32, libc::SIGINT) };
    let t0 = Instant::now();
    while emulator.try_wait().unwrap().is_none() && t0.elapsed() < PATIENCE {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = emulator.kill();
    let err = emulator.wait_with_output().unwrap();
    reader.join().unwrap();
    let emu = format!("{}{}", said.lock().unwrap(), text(&err));
    let log = text(&out);
    assert!(out.status.success(), "{log}\n--- emulator:\n{emu}");
    assert!(
        log.contains(&format!("{steps} steps")) && log.contains("step budget"),
        "{log}"
    );
    for c in ["< command", "< streamon", "< takeoff", "< land"] {
        assert!(emu.contains(c), "the emulator never got {c:?}:\n{emu}");
    }
    let frames: u64 = emu
        .split(" video frames")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(frames >= 10, "{emu}");
    let dir = tmp.path().join("fly");
    let cmds = std::fs::read_to_string(dir.join("commands.log")).unwrap();
    assert!(cmds.contains("> takeoff") && cmds.trim_end().lines().any(|l| l.ends_with("> land")));
    assert!(std::fs::read_to_string(dir.join("state.log"))
        .unwrap()
        .contains("bat:"));
    let csv = std::fs::read_to_string(dir.join("flights.csv")).unwrap();
    assert!(csv.starts_with("episode,safe_flight_m,ended_by"), "{csv}");
    assert!(dir.join("live.png").exists());
}

#[test]
fn ctrl_c_during_a_flight_lands() {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let drone = fake(&ports, FakeOptions::default());
    let mut child = fly_cmd(tmp.path(), drone.addr, &ports, &[])
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while drone.log().executed.len() < 5 {
        if child.try_wait().unwrap().is_some() {
            panic!(
                "fly ended early: {}",
                text(&child.wait_with_output().unwrap())
            );
        }
        assert!(t0.elapsed() < PATIENCE, "the flight never got going");
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let (out, _) = wait_bounded(child);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("Ctrl-C") && log.contains("(landed)"), "{log}");
    let l = drone.log();
    assert_eq!(l.executed.last().map(String::as_str), Some("land"), "{l:?}");
    assert!(!l.flying);
}

/// `navrl fly` with the real drone's timeouts against an emulator with `opts`' fault.
fn fly_through_fault(opts: FakeOptions) -> (tempfile::TempDir, FakeTello, String, Duration) {
    fly_through_fault_forged(opts, None)
}

/// The same, with a host beside the drone forging `forge` to the state port meanwhile.
fn fly_through_fault_forged(
    opts: FakeOptions,
    forge: Option<&'static str>,
) -> (tempfile::TempDir, FakeTello, String, Duration) {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let drone = fake(&ports, opts);
    let _forger = forge.map(|line| Forger::start(ports.state_to(), line));
    let real = real_timeouts();
    let real: Vec<&str> = real.iter().map(String::as_str).collect();
    let child = fly_cmd(tmp.path(), drone.addr, &ports, &real)
        .spawn()
        .unwrap();
    let (out, ended) = wait_bounded(child);
    let log = text(&out);
    assert!(!out.status.success(), "a lost drone is a failure: {log}");
    assert!(log.contains("link lost"), "{log}");
    // From the moment the drone went quiet, the link timeout bounds every wait: the flight
    // is over before a single move timeout could have run out.
    let quiet = drone.log().muted_at.expect("the fault happened");
    let took = ended.saturating_duration_since(quiet);
    eprintln!("the flight ended {took:?} after the drone went quiet");
    assert!(
        took < Duration::from_millis(REAL_MOVE_TIMEOUT_MS),
        "gave up {took:?} after the drone went quiet: {log}"
    );
    (tmp, drone, log, took)
}

#[test]
fn a_drone_that_goes_silent_mid_flight_is_given_up_on_in_bounded_time() {
    let (_tmp, _drone, log, _) = fly_through_fault(FakeOptions {
        silent_after: Some(12),
        ..Default::default()
    });
    assert!(log.contains("landing NOT confirmed"), "{log}");
}

#[test]
fn a_one_way_fade_ends_the_flight_without_flying_a_move_twice() {
    let (tmp, drone, _, _) = fly_through_fault(FakeOptions {
        fade_after: Some(12),
        ..Default::default()
    });
    each_move_sent_once_flown_once(tmp.path(), &drone);
}

#[test]
fn forged_hover_states_do_not_keep_a_silent_drone_alive() {
    // Silent mid-flight, a host beside it forging hover samples at 20 Hz: given up on in the
    // same bounded time (fly_through_fault's bound), nothing resent.
    let (tmp, drone, log, _) = fly_through_fault_forged(
        FakeOptions {
            silent_after: Some(12),
            ..Default::default()
        },
        Some(HOVER_STATE),
    );
    assert!(log.contains("landing NOT confirmed"), "{log}");
    let cmds = std::fs::read_to_string(tmp.path().join("fly/commands.log")).unwrap();
    assert_eq!(cmds.matches("> land").count(), 1, "{cmds}");
    let heard = drone.log().received.len();
    assert!(heard <= 12, "{heard} commands reached the silent drone");
}

/// `fly` in-process on the operator's `keys`, for (steps, episodes) at most.
fn fly_keys(
    cfg: &Config,
    dir: &Path,
    ck: &Path,
    (steps, episodes): (u64, Option<u64>),
    keys: &str,
) -> FlightSummary {
    fly::fly(
        cfg,
        &FlyArgs {
            checkpoint: ck,
            train_type: None,
            out: &dir.join("fly"),
            max_steps: Some(steps),
            episodes,
            keys: Some(keys),
            inject_panic_at: None,
        },
    )
    .unwrap()
}

/// Flies the operator's keys over the flat floor, a host forging `forge` meanwhile.
fn fly_flat(forge: Option<&'static str>) -> (FlightSummary, FakeLog) {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let mut o = ports.overrides();
    o.push(format!("fly.move_timeout_ms={REAL_MOVE_TIMEOUT_MS}"));
    let mut cfg = tello_cfg(&o);
    let drone = fake(
        &ports,
        FakeOptions {
            realtime: true,
            ..Default::default()
        },
    );
    cfg.fly.drone = drone.addr;
    let ck = checkpoint(tmp.path(), &cfg);
    let forger = forge.map(|line| Forger::start(ports.state_to(), line));
    let s = fly_keys(
        &cfg,
        tmp.path(),
        &ck,
        (8, None),
        "0:w,1:w,2:d,3:w,4:a,5:w,6:w,7:d",
    );
    if let Some(f) = forger {
        assert!(f.stop() > 0);
    }
    (s, drone.log())
}

#[test]
fn forged_crash_states_during_a_clean_flight_change_nothing() {
    let (clean, clean_log) = fly_flat(None);
    let (forged, forged_log) = fly_flat(Some(CRASH_STATE));
    assert_eq!(clean.crashes, 0, "{clean:?}");
    assert_eq!(
        (&forged.stop, forged.crashes, forged.landed, forged.steps),
        (&clean.stop, clean.crashes, clean.landed, clean.steps),
        "{forged:?}"
    );
    assert_eq!(forged_log.executed, clean_log.executed);
}

fn each_move_sent_once_flown_once(tmp: &Path, drone: &FakeTello) {
    let cmds = std::fs::read_to_string(tmp.join("fly/commands.log")).unwrap();
    let sent = ["> forward", "> cw", "> ccw"]
        .iter()
        .map(|m| cmds.matches(m).count())
        .sum::<usize>();
    let l = drone.log();
    assert_eq!(
        moves(&l.executed).len(),
        sent,
        "every move sent once, flown once: {cmds}"
    );
    assert_eq!(l.executed.last().map(String::as_str), Some("land"), "{l:?}");
    assert!(!l.flying, "the fade still carried the landing to the drone");
}

/// Flies into [`WallAhead`] under the operator's forward key until `episodes` crashes.
fn fly_into_the_wall(opts: FakeOptions, extra: &[&str]) -> (FlightSummary, FakeLog) {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let mut o = ports.overrides();
    o.push(format!("fly.move_timeout_ms={REAL_MOVE_TIMEOUT_MS}"));
    o.extend(extra.iter().map(|e| e.to_string()));
    let mut cfg = tello_cfg(&o);
    let drone = FakeTello::start_in(
        ports.state_to(),
        FakeOptions {
            video_to: Some(ports.video_to()),
            video_size: (160, 120),
            video_fps: 15.0,
            realtime: true,
            ..opts
        },
        Box::new(WallAhead),
    )
    .unwrap();
    cfg.fly.drone = drone.addr;
    let ck = checkpoint(tmp.path(), &cfg);
    let s = fly_keys(
        &cfg,
        tmp.path(),
        &ck,
        (20, Some(2)),
        "0:t,1:w,2:w,3:w,4:w,5:w,6:w",
    );
    (s, drone.log())
}

fn count(l: &FakeLog, cmd: &str) -> usize {
    l.executed.iter().filter(|c| *c == cmd).count()
}

#[test]
fn a_collision_that_stops_the_motors_is_a_crash_and_the_drone_takes_off_again() {
    let (s, l) = fly_into_the_wall(
        FakeOptions {
            collision_reply: CollisionReply::Error,
            hit_stops_motors: true,
            ..Default::default()
        },
        &[],
    );
    assert_eq!(s.stop, StopReason::Episodes, "{s:?}");
    assert_eq!((s.crashes, s.flights_m.len()), (2, 2), "{s:?}");
    assert!(s.landed, "{s:?}");
    assert_eq!(l.collisions, 2);
    assert_eq!(
        count(&l, "takeoff"),
        3,
        "again after each crash: {:?}",
        l.executed
    );
    assert_eq!(count(&l, "forward 50"), 2, "{:?}", l.executed);
    assert_eq!(l.executed.last().map(String::as_str), Some("land"));
    assert!(!l.flying);
}

#[test]
fn a_collision_answered_by_nothing_while_hovering_is_a_crash() {
    let (s, l) = fly_into_the_wall(
        FakeOptions {
            collision_reply: CollisionReply::Silent,
            ..Default::default()
        },
        &[],
    );
    assert_eq!(
        (s.stop.clone(), s.crashes),
        (StopReason::Episodes, 2),
        "{s:?}"
    );
    assert!(s.landed);
    assert_eq!(count(&l, "takeoff"), 1, "{:?}", l.executed);
    assert_eq!(
        count(&l, "cw 180"),
        2,
        "turned away after each: {:?}",
        l.executed
    );
    assert_eq!(count(&l, "forward 50"), 2, "never resent: {:?}", l.executed);
}

#[test]
fn without_retakeoff_a_motors_off_crash_ends_the_flight_with_the_drone_down() {
    let (s, l) = fly_into_the_wall(
        FakeOptions {
            collision_reply: CollisionReply::Error,
            hit_stops_motors: true,
            ..Default::default()
        },
        &["fly.retakeoff=false"],
    );
    assert_eq!(s.stop, StopReason::Grounded, "{s:?}");
    assert!(s.landed, "the state shows it down: {s:?}");
    assert_eq!((s.crashes, s.flights_m.len()), (1, 1));
    assert_eq!(count(&l, "takeoff"), 1, "{:?}", l.executed);
    assert!(!l.flying);
}

#[test]
fn low_battery_refuses_takeoff_and_lands_in_flight() {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let drone = fake(
        &ports,
        FakeOptions {
            battery: 15.0,
            ..Default::default()
        },
    );
    let child = fly_cmd(tmp.path(), drone.addr, &ports, &[])
        .spawn()
        .unwrap();
    let (out, _) = wait_bounded(child);
    assert!(!out.status.success());
    assert!(
        text(&out).contains("below fly.min_battery"),
        "{}",
        text(&out)
    );
    assert!(drone.log().executed.is_empty(), "never took off");
    drop(drone);

    let ports = Ports::new();
    let drone = fake(
        &ports,
        FakeOptions {
            battery: 24.0,
            drain_per_min: 300.0,
            ..Default::default()
        },
    );
    let child = fly_cmd(tmp.path(), drone.addr, &ports, &[])
        .spawn()
        .unwrap();
    let (out, _) = wait_bounded(child);
    let log = text(&out);
    assert!(out.status.success() && log.contains("low battery"), "{log}");
    assert_eq!(
        drone.log().executed.last().map(String::as_str),
        Some("land")
    );
}

#[test]
fn the_maximum_flight_time_and_a_panic_in_the_loop_both_land() {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let drone = fake(&ports, FakeOptions::default());
    let child = fly_cmd(
        tmp.path(),
        drone.addr,
        &ports,
        &["--set", "fly.max_flight_s=1"],
    )
    .spawn()
    .unwrap();
    let (out, _) = wait_bounded(child);
    let log = text(&out);
    assert!(
        out.status.success() && log.contains("maximum flight time"),
        "{log}"
    );
    assert_eq!(
        drone.log().executed.last().map(String::as_str),
        Some("land")
    );
    drop(drone);

    let ports = Ports::new();
    let drone = fake(&ports, FakeOptions::default());
    let child = fly_cmd(tmp.path(), drone.addr, &ports, &["--inject-panic-at", "3"])
        .spawn()
        .unwrap();
    let (out, _) = wait_bounded(child);
    let log = text(&out);
    assert!(
        !out.status.success() && log.contains("injected panic"),
        "{log}"
    );
    let l = drone.log();
    assert_eq!(l.executed.last().map(String::as_str), Some("land"), "{l:?}");
    assert_eq!(
        l.executed.len(),
        1 + 3 + 1,
        "takeoff, 3 moves, land: {:?}",
        l.executed
    );
}

#[test]
fn last2_fine_tuning_in_flight_keeps_the_frozen_layers_and_the_operators_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let ports = Ports::new();
    let mut o = ports.overrides();
    o.extend([
        "finetune.wait_before_train=8".to_string(),
        "finetune.epsilon_saturation=20".into(),
        "rl.batch=8".into(),
        "fly.checkpoint_every=10".into(),
    ]);
    let cfg = tello_cfg(&o);
    let world = SimWorld::new(&cfg, "cloud", 0, 160, 120).unwrap();
    let drone = FakeTello::start_in(
        ports.state_to(),
        FakeOptions {
            video_to: Some(ports.video_to()),
            video_size: (160, 120),
            video_fps: 15.0,
            drop_replies: 0.3,
            seed: 3,
            ..Default::default()
        },
        Box::new(world),
    )
    .unwrap();
    let mut cfg = cfg;
    cfg.fly.drone = drone.addr;
    let ck = checkpoint(tmp.path(), &cfg);
    let out = tmp.path().join("fly");
    // The operator takes over for three moves, gives control back, then marks a crash.
    let s = fly::fly(
        &cfg,
        &FlyArgs {
            checkpoint: &ck,
            train_type: Some(TrainType::Last(2)),
            out: &out,
            max_steps: Some(40),
            episodes: None,
            keys: Some("2:t,3:w,4:d,5:w,6:t,12:c"),
            inject_panic_at: None,
        },
    )
    .unwrap();
    assert_eq!(s.stop, StopReason::StepBudget, "{s:?}");
    assert!(s.landed);
    assert_eq!(s.expert_steps, 3, "the operator's steps stay in the replay");
    assert!(!s.flights_m.is_empty(), "the marked crash ends an episode");
    let spec = cfg.net_spec().unwrap();
    let device = model::device_for(cfg.model.backend).unwrap();
    let before = weights(&model::load(&ck, &spec, &device).unwrap().0);
    let after = weights(
        &model::load(&out.join("weights.safetensors"), &spec, &device)
            .unwrap()
            .0,
    );
    let frozen = 5 + 2 * TrainType::Last(2).frozen_fc_levels().unwrap();
    for (i, (a, b)) in after.iter().zip(&before).enumerate() {
        if i < frozen {
            assert_eq!(a, b, "tensor {i} is frozen and must be bit-identical");
        } else {
            assert_ne!(a, b, "tensor {i} trains and must change");
        }
    }
    // 30% of the replies were lost, yet no move was flown twice: the emulator executed one
    // move per step, plus the turn away after each collision it reported.
    let l = drone.log();
    let moves = moves(&l.executed).len() as u64;
    assert!(
        moves >= s.steps && moves <= s.steps + l.collisions as u64,
        "{moves} moves for {} steps and {} collisions: {:?}",
        s.steps,
        l.collisions,
        l.executed
    );

    // The flight is a dataset: replayed, it fills the replay exactly as the flight did.
    let rec = fly::dataset::RecordedFlight::open(&out).unwrap();
    assert_eq!(rec.steps.len() as u64, s.steps, "one record per step");
    assert_eq!(rec.steps.iter().filter(|r| r.expert).count(), 3);
    assert!(rec
        .steps
        .iter()
        .any(|r| r.done && r.crash == Some(fly::dataset::CrashKind::Marked)));
    assert!(
        rec.steps.iter().all(|r| r.state.is_some()),
        "state at every step"
    );
    let policy = fly::TelloPolicy::load(&cfg, &ck, TrainType::Last(2)).unwrap();
    let replayed = fly::from_flights::replay_flights(policy, std::slice::from_ref(&out)).unwrap();
    assert_eq!(s.transitions as u64, s.steps, "one transition per step");
    assert_eq!(replayed.replay.len(), s.transitions);
    assert_eq!(replayed.replay.pinned(), s.expert_steps);
    assert_eq!(
        replayed.replay.digest(),
        s.replay_digest,
        "the same transitions"
    );

    // Off the drone: last2 trains on them, and the frozen layers stay as they were.
    let off = tmp.path().join("offline");
    let f = fly::from_flights::finetune_from_flights(
        &cfg,
        &fly::from_flights::FromFlightsArgs {
            checkpoint: &ck,
            flights: std::slice::from_ref(&out),
            train_type: TrainType::Last(2),
            iterations: 30,
            out: &off,
        },
    )
    .unwrap();
    assert_eq!(f.replay_digest, s.replay_digest);
    let tuned = weights(&model::load(&f.weights, &spec, &device).unwrap().0);
    for (i, (a, b)) in tuned.iter().zip(&before).enumerate() {
        assert_eq!(a == b, i < frozen, "tensor {i}");
    }
    // The real-hallway MSF of the flight, from its flights.csv, through the CLI.
    let o = Command::new(BIN)
        .args(["eval-msf", "--flights"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success() && text(&o).contains("real-hallway MSF over 1 flights"),
        "{}",
        text(&o)
    );
}
