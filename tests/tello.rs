//! The Tello client against the emulator on loopback: a flight, lost replies and lost
//! commands that must not make a move happen twice (and must not hover the drone for a whole
//! move timeout), a drone that goes silent, a one-way fade, and collisions answered the ways a
//! real drone can answer them.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use navrl::tello::fake::{CollisionReply, FakeOptions, FakeTello, FakeWorld, FlatWorld};
use navrl::tello::{Answer, Command, LinkLost, Query, Reply, Tello, TelloConfig};

use crate::common::{eventually, moves, PATIENCE};

/// The test client's timeouts and tries (a real drone's are longer), which bound its waits.
const REPLY_TIMEOUT: Duration = Duration::from_millis(300);
const LINK_TIMEOUT: Duration = Duration::from_millis(800);
const RETRIES: u32 = 4;
/// The move timeout of the fast tests, whose emulator answers a move at once.
const MOVE_TIMEOUT: Duration = Duration::from_millis(1200);

/// A free loopback address for the client's state socket.
fn free_port() -> std::net::SocketAddr {
    ([127, 0, 0, 1], crate::common::free_port()).into()
}

fn connect(opts: FakeOptions) -> (FakeTello, Tello) {
    connect_in(opts, Box::new(FlatWorld), MOVE_TIMEOUT)
}

/// The emulator in `world`, and a client with the given move timeout.
fn connect_in(
    opts: FakeOptions,
    world: Box<dyn FakeWorld>,
    move_timeout: Duration,
) -> (FakeTello, Tello) {
    let state = free_port();
    let fake = FakeTello::start_in(state, opts, world).unwrap();
    let tello = client(&fake, state, move_timeout);
    await_state(&tello);
    (fake, tello)
}

/// Waits for the client's first state sample.
fn await_state(tello: &Tello) {
    eventually(PATIENCE, "the state stream", || tello.state().is_some());
}

/// How often the client's log shows `wire` sent.
fn sends(log: &[String], wire: &str) -> usize {
    let sent = format!("> {wire}");
    log.iter().filter(|l| l.ends_with(&sent)).count()
}

/// The test client of `fake`, its state arriving at `state`.
fn client(fake: &FakeTello, state: std::net::SocketAddr, move_timeout: Duration) -> Tello {
    Tello::connect(TelloConfig {
        drone: fake.addr,
        local: "127.0.0.1:0".parse().unwrap(),
        state,
        reply_timeout: REPLY_TIMEOUT,
        move_timeout,
        retries: RETRIES,
        keepalive: Duration::from_secs(5),
        link_timeout: LINK_TIMEOUT,
    })
    .unwrap()
}

/// A turn on a drone that hears nothing back (its client waiting up to `REAL_MOVE_TIMEOUT`
/// for a reply) ends as a lost link once the state has been quiet for the link timeout: sent
/// once, and over before a single move timeout could have run out.
fn turn_is_lost_within_the_link_timeout(tello: &Tello) {
    tello.take_log();
    let t0 = Instant::now();
    let err = tello.fly_move(Command::Ccw(45)).unwrap_err();
    let took = t0.elapsed();
    assert!(err.downcast_ref::<LinkLost>().is_some(), "{err:#}");
    assert!(
        took < REAL_MOVE_TIMEOUT,
        "gave up after {took:?}: the move timeout, not the link timeout ({LINK_TIMEOUT:?})"
    );
    let (log, _) = tello.take_log();
    assert_eq!(sends(&log, "ccw 45"), 1, "resent on a lost link: {log:?}");
}

/// The real drone's 8-second move timeout: no test below may wait it out.
const REAL_MOVE_TIMEOUT: Duration = Duration::from_secs(8);

/// The emulator answering moves once flown, in `world`, and a client with the real drone's
/// move timeout.
fn connect_realtime(opts: FakeOptions, world: Box<dyn FakeWorld>) -> (FakeTello, Tello) {
    connect_in(
        FakeOptions {
            realtime: true,
            ..opts
        },
        world,
        REAL_MOVE_TIMEOUT,
    )
}

#[test]
fn a_full_command_flight() {
    let (fake, tello) = connect(FakeOptions::default());
    assert_eq!(tello.send(Command::Takeoff).unwrap(), Reply::Ok);
    assert_eq!(tello.send(Command::Forward(50)).unwrap(), Reply::Ok);
    assert_eq!(tello.send(Command::Cw(45)).unwrap(), Reply::Ok);
    assert_eq!(
        tello.send(Command::Read(Query::Battery)).unwrap(),
        Reply::Value(87.0)
    );
    assert_eq!(
        tello.send(Command::Read(Query::Temp)).unwrap(),
        Reply::Range(85.0, 88.0)
    );
    assert_eq!(
        tello.send(Command::Rc(0, 0, 0, 0)).unwrap(),
        Reply::Ok,
        "rc is never waited on"
    );
    assert!(
        tello.send(Command::Forward(600)).is_err(),
        "out of range is never sent"
    );
    assert!(!tello.link_lost());
    assert_eq!(tello.send(Command::Land).unwrap(), Reply::Ok);
    let log = fake.log();
    assert_eq!(log.executed, ["takeoff", "forward 50", "cw 45", "land"]);
    assert!(!log.received.iter().any(|r| r.contains("600")));
    assert!(!log.flying);
}

#[test]
fn lost_replies_never_make_a_move_happen_twice() {
    let (fake, tello) = connect(FakeOptions {
        drop_replies: 0.3,
        seed: 7,
        ..Default::default()
    });
    tello.send(Command::Takeoff).unwrap();
    for _ in 0..8 {
        tello.send(Command::Forward(20)).unwrap();
    }
    for _ in 0..5 {
        assert_eq!(
            tello.send(Command::Read(Query::Battery)).unwrap(),
            Reply::Value(87.0)
        );
    }
    let log = fake.log();
    let forwards = log
        .executed
        .iter()
        .filter(|c| c.starts_with("forward"))
        .count();
    assert_eq!(forwards, 8, "executed: {:?}", log.executed);
    assert!(
        log.received.len() > log.executed.len() + 5,
        "some replies were lost and queries resent"
    );
}

#[test]
fn a_silent_drone_is_given_up_on_within_a_bounded_time() {
    let (_fake, tello) = connect(FakeOptions {
        silent_after: Some(2),
        ..Default::default()
    });
    tello.send(Command::Takeoff).unwrap();
    tello.take_log();
    let t0 = Instant::now();
    let err = tello.send(Command::Read(Query::Height)).unwrap_err();
    let took = t0.elapsed();
    assert!(format!("{err:#}").contains("did not answer"), "{err:#}");
    // The quiet state stream ends the wait, before the tries run out.
    assert!(err.downcast_ref::<LinkLost>().is_some(), "{err:#}");
    let (log, _) = tello.take_log();
    let tries = sends(&log, "height?");
    assert!((1..=RETRIES as usize + 1).contains(&tries), "{log:?}");
    // Every wait the client may make: each try's reply timeout, and the link timeout.
    let longest = REPLY_TIMEOUT * (RETRIES + 1) + LINK_TIMEOUT;
    assert!(took < longest, "took {took:?}, more than {longest:?}");
    eventually(PATIENCE, "the link counted lost once no state came", || {
        tello.link_lost()
    });
}

#[test]
fn keepalive_queries_keep_an_idle_drone_from_auto_landing() {
    let state = free_port();
    let fake = FakeTello::start(state, FakeOptions::default()).unwrap();
    let keepalive = Duration::from_millis(300);
    let cfg = TelloConfig {
        drone: fake.addr,
        local: "127.0.0.1:0".parse().unwrap(),
        state,
        keepalive,
        ..TelloConfig::default()
    };
    let t0 = Instant::now();
    let tello = Tello::connect(cfg).unwrap();
    let queries = || {
        fake.log()
            .received
            .iter()
            .filter(|c| *c == "battery?")
            .count()
    };
    eventually(PATIENCE, "three keepalive queries", || queries() >= 3);
    // Each goes out only once nothing was sent for a keepalive period: never a flood.
    let took = t0.elapsed();
    assert!(
        took >= keepalive * 3,
        "{} keepalive queries within {took:?}, at one per {keepalive:?} of silence",
        queries()
    );
    drop(tello);
    // The real drone stays the default; tests always point elsewhere.
    assert_eq!(
        TelloConfig::default().drone.to_string(),
        "192.168.10.1:8889"
    );
}

#[test]
fn the_camera_stream_decodes_to_the_emulated_view_and_only_the_newest_frame_is_kept() {
    use navrl::tello::fake::{BodyPose, FakeWorld, FlatWorld};
    use navrl::tello::VideoReceiver;
    let video =
        VideoReceiver::start("127.0.0.1:0".parse().unwrap(), [127, 0, 0, 1].into()).unwrap();
    let (fake, tello) = connect(FakeOptions {
        video_to: Some(video.addr),
        video_size: (320, 240),
        video_fps: 20.0,
        ..Default::default()
    });
    assert!(video.newest().is_none(), "nothing before streamon");
    tello.send(Command::StreamOn).unwrap();
    let first = video
        .wait_until(PATIENCE, |_| true)
        .expect("a decoded frame");
    assert_eq!((first.width, first.height), (320, 240));
    let later = video
        .wait_until(PATIENCE, |f| f.seq > first.seq + 5)
        .expect("the stream keeps coming");
    // The drone sits on the floor at the start pose: the picture is the world's view of it.
    let expected = FlatWorld
        .render(
            BodyPose {
                z_m: 0.0,
                ..fake.log().pose
            },
            320,
            240,
        )
        .unwrap();
    let diff: f64 = later
        .rgb
        .iter()
        .zip(&expected)
        .map(|(&a, &b)| (a as f64 - b as f64).abs())
        .sum::<f64>()
        / expected.len() as f64;
    assert!(diff < 12.0, "mean abs difference {diff:.1} of 255");
    let stats = video.stats();
    assert!(stats.decoded >= 6 && stats.errors == 0, "{stats:?}");
    tello.send(Command::StreamOff).unwrap();
}

#[test]
fn a_stream_joined_midway_is_decoded_from_the_next_keyframe() {
    use navrl::tello::VideoReceiver;
    // Start the receiver late: the first datagrams it sees are P-frames without SPS/PPS.
    let port = free_port();
    let fps = 10.0;
    let (fake, tello) = connect(FakeOptions {
        video_to: Some(port),
        video_size: (160, 120),
        video_fps: fps,
        ..Default::default()
    });
    tello.send(Command::StreamOn).unwrap();
    // The emulator's stream has a keyframe every second (every `fps` frames), the first
    // frame one: join in the first half of a second, P-frames behind a keyframe.
    let gop = fps as u64;
    eventually(PATIENCE, "a keyframe and P-frames after it", || {
        let sent = fake.log().frames_sent;
        sent > gop && (1..=gop / 2).contains(&(sent % gop))
    });
    let video = VideoReceiver::start(port, [127, 0, 0, 1].into()).unwrap();
    let f = video
        .wait_until(PATIENCE, |_| true)
        .expect("decoding starts at the next keyframe");
    assert_eq!((f.width, f.height), (160, 120));
    let stats = video.stats();
    assert!(
        stats.skipped > 0,
        "joined at a keyframe, not midway: {stats:?}"
    );
}

#[test]
fn a_drone_that_goes_silent_mid_move_is_given_up_on_within_the_link_timeout() {
    let (fake, tello) = connect_realtime(
        FakeOptions {
            silent_after: Some(2),
            ..Default::default()
        },
        Box::new(FlatWorld),
    );
    tello.send(Command::Takeoff).unwrap();
    let t0 = Instant::now();
    let err = tello.fly_move(Command::Forward(50)).unwrap_err();
    let took = t0.elapsed();
    assert!(err.downcast_ref::<LinkLost>().is_some(), "{err:#}");
    // The link timeout, not the move timeout (times the tries).
    assert!(
        took < REAL_MOVE_TIMEOUT,
        "gave up after {took:?}: the move timeout, not the link timeout ({LINK_TIMEOUT:?})"
    );
    // On the lost link nothing waits for a reply, and nothing is sent twice.
    tello.take_log();
    let t0 = Instant::now();
    assert!(tello.fly_move(Command::Land).is_err());
    let landing = t0.elapsed();
    let t0 = Instant::now();
    assert!(tello.send(Command::StreamOff).is_err());
    let streamoff = t0.elapsed();
    assert!(
        landing < REPLY_TIMEOUT && streamoff < REPLY_TIMEOUT,
        "waited {landing:?} and {streamoff:?} on a lost link"
    );
    let (log, _) = tello.take_log();
    assert_eq!(sends(&log, "land"), 1, "the landing is sent blind: {log:?}");
    assert!(sends(&log, "streamoff") <= 1, "{log:?}");
    let sent = fake.log().received;
    assert_eq!(
        sent,
        ["command", "takeoff"],
        "the silent drone heard nothing"
    );
}

#[test]
fn a_one_way_fade_never_flies_a_move_twice_and_still_lands() {
    // Commands 4 and later still reach the drone and execute, but nothing comes back.
    let (fake, tello) = connect_realtime(
        FakeOptions {
            fade_after: Some(3),
            ..Default::default()
        },
        Box::new(FlatWorld),
    );
    tello.send(Command::Takeoff).unwrap();
    tello.send(Command::Forward(20)).unwrap();
    turn_is_lost_within_the_link_timeout(&tello);
    assert!(
        tello.fly_move(Command::Land).is_err(),
        "unconfirmed on a dead link"
    );
    eventually(PATIENCE, "the landing reaches the drone", || {
        fake.log().executed.last().map(String::as_str) == Some("land")
    });
    let log = fake.log();
    assert_eq!(
        log.executed,
        ["takeoff", "forward 20", "ccw 45", "land"],
        "the turn flown once, the landing heard"
    );
    assert!(!log.flying);
}

#[test]
fn lost_replies_and_lost_commands_end_with_the_state_not_the_move_timeout() {
    let (fake, tello) = connect_realtime(
        FakeOptions {
            drop_replies: 0.4,
            drop_commands: 0.2,
            seed: 11,
            ..Default::default()
        },
        Box::new(FlatWorld),
    );
    tello.send(Command::Takeoff).unwrap();
    let (mut lost, mut resent) = (0, 0);
    for i in 0..10 {
        let cmd = if i % 2 == 0 {
            Command::Ccw(45)
        } else {
            Command::Forward(50)
        };
        let t0 = Instant::now();
        let o = tello.fly_move(cmd).unwrap();
        let took = t0.elapsed();
        if o.crash().is_some() {
            panic!("{o:?}\n{}", tello.take_log().0.join("\n"));
        }
        if o.answer == Answer::Lost {
            lost += 1;
        }
        resent += o.sends - 1;
        // A lost reply costs the wait for the state to show the move settled, a lost command
        // a reply timeout and the move again: neither waits out the move timeout.
        assert!(took < REAL_MOVE_TIMEOUT, "{cmd} took {took:?} ({o:?})");
    }
    assert!(
        lost >= 2 && resent >= 1,
        "{lost} lost replies, {resent} resends"
    );
    let log = fake.log();
    assert_eq!(moves(&log.executed).len(), 10, "{:?}", log.executed);
}

#[test]
fn collisions_are_crashes_whatever_the_drone_answers() {
    for (reply, motors_off) in [
        (CollisionReply::Error, false),
        (CollisionReply::Silent, false),
        (CollisionReply::Ok, false),
        (CollisionReply::Error, true),
        (CollisionReply::Silent, true),
    ] {
        let what = format!("{reply:?}, motors off: {motors_off}");
        let (fake, tello) = connect_realtime(
            FakeOptions {
                collision_reply: reply,
                hit_stops_motors: motors_off,
                ..Default::default()
            },
            Box::new(crate::common::WallAhead),
        );
        tello.send(Command::Takeoff).unwrap();
        let free = tello.fly_move(Command::Cw(45)).unwrap();
        assert_eq!(free.crash(), None, "{what}: a turn is no crash: {free:?}");
        let t0 = Instant::now();
        let hit = tello.fly_move(Command::Forward(50)).unwrap();
        let took = t0.elapsed();
        assert!(hit.crash().is_some(), "{what}: {hit:?}");
        // A silent drone's missing reply is not waited for: the state shows the hit.
        assert!(took < REAL_MOVE_TIMEOUT, "{what}: took {took:?}");
        assert_eq!(hit.sends, 1, "{what}: a hit move is never resent");
        if motors_off {
            assert!(
                tello.wait_on_ground(),
                "{what}: the state never showed it down"
            );
        } else {
            let after = Instant::now();
            eventually(PATIENCE, "a state sample after the hit", || {
                tello.state().is_some_and(|s| s.received > after)
            });
            assert_eq!(tello.on_ground(), Some(false), "{what}: it hovers on");
        }
        let l = fake.log();
        assert_eq!(l.flying, !motors_off, "{what}");
        assert_eq!(l.collisions, 1, "{what}");
    }
}

#[test]
fn forged_state_from_another_host_decides_nothing() {
    use crate::common::{Forger, CRASH_STATE, HOVER_STATE};
    // The drone goes silent after takeoff while a host beside it forges hover samples: the
    // link must still be lost within the link timeout and the move neither resent nor done.
    let state = free_port();
    let fake = FakeTello::start(
        state,
        FakeOptions {
            realtime: true,
            silent_after: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    let forger = Forger::start(state, HOVER_STATE);
    let tello = client(&fake, state, REAL_MOVE_TIMEOUT);
    tello.send(Command::Takeoff).unwrap();
    turn_is_lost_within_the_link_timeout(&tello);
    assert!(tello.link_lost(), "forged samples kept the link alive");
    assert!(forger.stop() > 10);
    assert!(
        tello.foreign_datagrams() > 10,
        "{}",
        tello.foreign_datagrams()
    );
    assert_eq!(fake.log().received, ["command", "takeoff"]);

    // A clean flight while a host forges crash samples: the state is the drone's.
    let state = free_port();
    let fake = FakeTello::start(state, FakeOptions::default()).unwrap();
    let forger = Forger::start(state, CRASH_STATE);
    let tello = client(&fake, state, MOVE_TIMEOUT);
    await_state(&tello);
    tello.send(Command::Takeoff).unwrap();
    for _ in 0..3 {
        let out = tello.fly_move(Command::Forward(20)).unwrap();
        assert!(out.crash().is_none(), "{out:?}");
        let s = tello.state().unwrap();
        assert!(
            s.pitch.abs() < 10 && s.roll.abs() < 10,
            "a forged sample: {s:?}"
        );
    }
    assert!(forger.stop() > 0);
    assert_eq!(moves(&fake.log().executed).len(), 3);
}

#[test]
fn the_emulator_answers_only_its_client() {
    let (fake, tello) = connect(FakeOptions::default());
    let intruder = UdpSocket::bind("127.0.0.2:0").unwrap();
    intruder.send_to(b"takeoff", fake.addr).unwrap();
    // The emulator reads its datagrams in order and answers as it reads: once the client
    // has its answer, an answer to the intruder, sent before, would be waiting.
    assert_eq!(
        tello.send(Command::Read(Query::Battery)).unwrap(),
        Reply::Value(87.0)
    );
    intruder.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 64];
    assert!(
        intruder.recv_from(&mut buf).is_err(),
        "the intruder got an answer"
    );
    let l = fake.log();
    assert!(!l.flying && l.executed.is_empty(), "{l:?}");
    assert_eq!(l.foreign, 1);
}
