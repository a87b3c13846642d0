//! What a move looks like in the state stream, and what the stream showed after one was sent.
//!
//! A Tello's reply says little: a lost reply does not mean a lost move, a collision is
//! answered by a plain `error`, by nothing, or even by `ok`, and a hard hit stops the motors.
//! The state stream (10 Hz: speeds in dm/s, height, yaw, attitude) says what happened, so the
//! client decides from both: a move is done when the stream shows motion that has settled, it
//! was never executed when fresh samples show no motion at all, and it ended in a crash when
//! the stream shows a hit (motors off, a drop of height, an attitude jump) or the drone
//! answered an error or nothing and the move ended short.

use super::protocol::Command;
use super::state::TelloState;

/// Consecutive still samples that end a move: 0.3 s.
const STILL_SAMPLES: usize = 3;
/// What a hovering Tello's stream still shows (its sensors jitter): speed in dm/s, height in
/// cm, yaw and attitude in degrees, sample to sample.
const HOVER_SPEED_DM: i32 = 1;
const HOVER_DH_CM: i32 = 2;
const HOVER_DYAW_DEG: i32 = 1;
const HOVER_DTILT_DEG: i32 = 3;
/// Pitch or roll beyond this is an impact, not flight (moves tilt a Tello by 5-15 degrees).
const ATTITUDE_JUMP_DEG: i32 = 25;
/// A horizontal move or a turn that loses this much height fell.
const HEIGHT_DROP_CM: i32 = 30;
/// Height at or below which the drone is on the ground (motors off, or landed).
const GROUND_CM: i32 = 0;
/// A move that covered less than this fraction of its distance or angle ended short.
const SHORT_FRACTION: f32 = 0.6;
/// The longest gap between two samples that counts towards the travelled distance: a gap in
/// the stream is not flight at the last speed seen.
const MAX_SAMPLE_GAP_S: f32 = 0.25;

/// What a motion command does, as the state stream can see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// A horizontal move of this many cm.
    Move {
        cm: i32,
    },
    /// A vertical move, cm, up positive.
    Climb {
        cm: i32,
    },
    /// A turn, degrees, clockwise positive (the Tello's yaw grows clockwise).
    Turn {
        deg: i32,
    },
    TakeOff,
    Land,
}

impl Expect {
    /// None for commands that do not move the drone.
    pub fn of(cmd: &Command) -> Option<Expect> {
        use Command::*;
        Some(match *cmd {
            Forward(cm) | Back(cm) | Left(cm) | Right(cm) => Expect::Move { cm },
            Up(cm) => Expect::Climb { cm },
            Down(cm) => Expect::Climb { cm: -cm },
            Cw(d) => Expect::Turn { deg: d },
            Ccw(d) => Expect::Turn { deg: -d },
            Takeoff => Expect::TakeOff,
            Land => Expect::Land,
            _ => return None,
        })
    }
}

/// What the state samples received since a move was sent show.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Evidence {
    /// Samples received after the send.
    pub samples: usize,
    /// Some sample showed speed or a change of height or heading.
    pub moved: bool,
    /// The last samples are still.
    pub quiet: bool,
    /// Quiet after motion (or quiet on the ground).
    pub settled: bool,
    /// Horizontal distance from the speeds, integrated over the samples.
    pub travelled_cm: f32,
    /// Change of heading, clockwise positive, unwrapped.
    pub turned_deg: i32,
    /// Newest height minus the height before the send.
    pub climbed_cm: i32,
    /// Height before the send minus the lowest height since.
    pub drop_cm: i32,
    /// Largest |pitch| or |roll| seen.
    pub max_tilt_deg: i32,
    /// The drone was airborne before the send.
    pub was_airborne: bool,
    /// The newest sample shows the drone on the ground.
    pub on_ground: bool,
}

fn wrap_deg(d: i32) -> i32 {
    (d + 540).rem_euclid(360) - 180
}

/// No speed beyond a hover's jitter.
fn no_speed(s: &TelloState) -> bool {
    [s.vgx, s.vgy, s.vgz]
        .iter()
        .all(|v| v.abs() <= HOVER_SPEED_DM)
}

/// No change of height, heading or attitude beyond a hover's jitter (an impact shows in the
/// attitude even when a move hardly got going).
fn unchanged(prev: &TelloState, s: &TelloState) -> bool {
    (s.h - prev.h).abs() <= HOVER_DH_CM
        && wrap_deg(s.yaw - prev.yaw).abs() <= HOVER_DYAW_DEG
        && (s.pitch - prev.pitch).abs() <= HOVER_DTILT_DEG
        && (s.roll - prev.roll).abs() <= HOVER_DTILT_DEG
}

/// Evidence from `samples` (oldest first, all received after the send) against `before`, the
/// newest sample at the send (None: the first sample after it stands in). The stream lags by
/// up to a sample, so the change from `before` to the first fresh sample may be the end of
/// the previous move: it counts towards distance, angle and height, but only speeds and
/// changes between fresh samples count as this move's motion.
pub fn evidence(before: Option<&TelloState>, samples: &[TelloState]) -> Evidence {
    let Some(base) = before.or(samples.first()) else {
        return Evidence::default();
    };
    let mut e = Evidence {
        samples: samples.len(),
        was_airborne: base.h > GROUND_CM,
        ..Evidence::default()
    };
    let (mut prev, mut lowest, mut run) = (base, base.h, 0usize);
    for (k, s) in samples.iter().enumerate() {
        let dt = s
            .received
            .saturating_duration_since(prev.received)
            .as_secs_f32()
            .min(MAX_SAMPLE_GAP_S);
        let speed_dm = ((s.vgx * s.vgx + s.vgy * s.vgy) as f32).sqrt();
        e.travelled_cm += speed_dm * 10.0 * dt;
        e.turned_deg += wrap_deg(s.yaw - prev.yaw);
        e.max_tilt_deg = e.max_tilt_deg.max(s.pitch.abs()).max(s.roll.abs());
        lowest = lowest.min(s.h);
        if no_speed(s) && (k == 0 || unchanged(prev, s)) {
            run += 1;
        } else {
            e.moved = true;
            run = 0;
        }
        prev = s;
    }
    if let Some(last) = samples.last() {
        e.climbed_cm = last.h - base.h;
        e.on_ground = last.h <= GROUND_CM;
        e.quiet = run >= STILL_SAMPLES;
        e.settled = e.quiet && (e.moved || e.on_ground);
    }
    e.drop_cm = base.h - lowest;
    e
}

impl Evidence {
    /// The stream shows the move over: it moved and settled (a landing: down and still).
    pub fn done(&self, expect: Expect) -> bool {
        match expect {
            Expect::Land => self.on_ground && self.settled,
            _ => self.moved && self.settled,
        }
    }

    /// Fresh samples show no motion at all: the command never reached the drone. (A drone
    /// on the ground can only have missed a takeoff.)
    pub fn not_started(&self, expect: Expect) -> bool {
        self.samples > 0 && !self.moved && (expect == Expect::TakeOff || !self.on_ground)
    }

    /// The move covered too little of its distance or angle.
    pub fn short(&self, expect: Expect) -> bool {
        match expect {
            Expect::Move { cm } => self.travelled_cm < SHORT_FRACTION * cm as f32,
            Expect::Climb { cm } => {
                (self.climbed_cm.abs() as f32) < SHORT_FRACTION * cm.abs() as f32
            }
            Expect::Turn { deg } => {
                ((self.turned_deg * deg.signum()) as f32) < SHORT_FRACTION * deg.abs() as f32
            }
            Expect::TakeOff | Expect::Land => false,
        }
    }

    /// Signs of a hit whatever the reply: motors off, a fall, an attitude jump.
    pub fn hit(&self, expect: Expect) -> Option<String> {
        let lands = matches!(expect, Expect::Land);
        let descends = lands || matches!(expect, Expect::Climb { cm } if cm < 0);
        if self.was_airborne && self.on_ground && !lands {
            return Some("the state shows it on the ground (motors off)".into());
        }
        if self.drop_cm > HEIGHT_DROP_CM && !descends {
            return Some(format!("the state shows it dropped {} cm", self.drop_cm));
        }
        if self.max_tilt_deg > ATTITUDE_JUMP_DEG {
            return Some(format!(
                "the state shows an attitude jump to {} degrees",
                self.max_tilt_deg
            ));
        }
        None
    }
}

/// What the drone answered to a move.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    Ok,
    /// An error reply, as sent ("error", "error Motor stop", ...).
    Error(String),
    /// No reply: the state stream decided.
    Lost,
}

/// A move as it went: the answer, what the state stream showed, how often it was sent.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveOutcome {
    pub cmd: Command,
    pub answer: Answer,
    pub evidence: Evidence,
    pub sends: u32,
}

impl MoveOutcome {
    /// Why this move counts as a crash, if it does: a hit the state shows, whatever the reply;
    /// or an error or no reply to a move that ended short.
    pub fn crash(&self) -> Option<String> {
        let expect = Expect::of(&self.cmd)?;
        if let Some(why) = self.evidence.hit(expect) {
            return Some(why);
        }
        let short = self.evidence.short(expect);
        match &self.answer {
            Answer::Error(t) if short => {
                Some(format!("it answered {t:?} and the move ended short"))
            }
            Answer::Lost if short => Some("no reply, and the move ended short".into()),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    fn sample(t0: Instant, k: u64, h: i32, yaw: i32, vgx: i32) -> TelloState {
        let mut s = crate::tello::parse_state(
            b"pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:60;temph:62;tof:10;h:0;bat:80;baro:1.0;time:0;agx:0;agy:0;agz:0;",
        )
        .unwrap();
        s.h = h;
        s.yaw = yaw;
        s.vgx = vgx;
        s.received = t0 + Duration::from_millis(100 * k);
        s
    }

    /// Samples at 10 Hz: `moving` with speed `v` dm/s, then `still` without.
    fn run(h: i32, yaw: &[i32], v: i32, still_n: usize) -> (TelloState, Vec<TelloState>) {
        let t0 = Instant::now();
        let before = sample(t0, 0, h, yaw[0], 0);
        let mut out = vec![];
        for (k, &y) in yaw.iter().enumerate().skip(1) {
            out.push(sample(t0, k as u64, h, y, v));
        }
        let last = *yaw.last().unwrap();
        for k in 0..still_n {
            out.push(sample(t0, (yaw.len() + k) as u64, h, last, 0));
        }
        (before, out)
    }

    #[test]
    fn a_full_forward_move_is_done_and_no_crash_whatever_the_reply() {
        // 5 samples at 10 dm/s: 50 cm.
        let (b, s) = run(80, &[0; 6], 10, 3);
        let e = evidence(Some(&b), &s);
        assert!(e.done(Expect::Move { cm: 50 }), "{e:?}");
        assert!((e.travelled_cm - 50.0).abs() < 1.0, "{e:?}");
        for answer in [Answer::Ok, Answer::Lost, Answer::Error("error".into())] {
            let o = MoveOutcome {
                cmd: Command::Forward(50),
                answer,
                evidence: e.clone(),
                sends: 1,
            };
            assert_eq!(o.crash(), None, "{o:?}");
        }
    }

    #[test]
    fn a_move_is_not_done_until_the_stream_settles() {
        let (b, s) = run(80, &[0; 6], 10, 2);
        assert!(!evidence(Some(&b), &s).done(Expect::Move { cm: 50 }));
        let (b, s) = run(80, &[0], 0, 4);
        let e = evidence(Some(&b), &s);
        assert!(e.not_started(Expect::Move { cm: 50 }), "{e:?}");
        assert!(!e.done(Expect::Move { cm: 50 }), "{e:?}");
    }

    #[test]
    fn an_error_on_a_short_move_is_a_crash_and_on_a_full_one_is_not() {
        let (b, s) = run(80, &[0; 3], 10, 3); // 20 cm of 50
        let e = evidence(Some(&b), &s);
        assert!(e.short(Expect::Move { cm: 50 }));
        let o = |answer| MoveOutcome {
            cmd: Command::Forward(50),
            answer,
            evidence: e.clone(),
            sends: 1,
        };
        assert!(o(Answer::Error("error".into())).crash().is_some());
        assert!(o(Answer::Lost).crash().is_some());
        assert_eq!(o(Answer::Ok).crash(), None, "ok without a hit is a move");
    }

    #[test]
    fn motors_off_a_fall_or_an_attitude_jump_are_crashes_even_after_ok() {
        let t0 = Instant::now();
        let before = sample(t0, 0, 80, 0, 0);
        let down: Vec<_> = (1..6).map(|k| sample(t0, k, 0, 0, 0)).collect();
        let e = evidence(Some(&before), &down);
        assert!(e.on_ground && e.settled && e.done(Expect::Land), "{e:?}");
        let o = MoveOutcome {
            cmd: Command::Forward(50),
            answer: Answer::Ok,
            evidence: e,
            sends: 1,
        };
        assert!(o.crash().unwrap().contains("ground"));

        let mut tilted = run(80, &[0; 6], 10, 3).1;
        tilted[2].pitch = 40;
        let e = evidence(Some(&before), &tilted);
        assert!(e.hit(Expect::Move { cm: 50 }).unwrap().contains("attitude"));

        let mut fell = run(80, &[0; 6], 10, 3).1;
        for s in &mut fell[3..] {
            s.h = 30;
        }
        let e = evidence(Some(&before), &fell);
        assert!(e.hit(Expect::Move { cm: 50 }).unwrap().contains("dropped"));
        assert_eq!(
            e.hit(Expect::Climb { cm: -50 }),
            None,
            "a descent is no fall"
        );
    }

    #[test]
    fn turns_unwrap_across_180_and_compare_with_their_angle() {
        // Clockwise 45 from 160: the Tello's yaw goes 160 -> 180 -> -175.
        let (b, s) = run(80, &[160, 170, 180, -175], 0, 3);
        let e = evidence(Some(&b), &s);
        assert_eq!(e.turned_deg, 25);
        assert!(e.done(Expect::Turn { deg: 45 }) && e.short(Expect::Turn { deg: 45 }));
        let (b, s) = run(80, &[160, 175, -170, -155], 0, 3);
        let e = evidence(Some(&b), &s);
        assert_eq!(e.turned_deg, 45);
        assert!(!e.short(Expect::Turn { deg: 45 }));
        assert!(
            e.short(Expect::Turn { deg: -45 }),
            "ccw 45 went the other way"
        );
    }
}
