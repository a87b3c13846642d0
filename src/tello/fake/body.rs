//! The emulated drone's body: where it is, the motion it is flying (so the state stream and
//! the camera show a move in progress, as a real Tello's do: speeds while it moves, the yaw
//! turning, the height changing, the attitude jumping on an impact), its battery, and the
//! state line it sends.

use std::time::{Duration, Instant};

use super::world::BodyPose;

/// Pitch shown around an impact (a Tello that hits a wall tips well past flight's 5-15 deg).
const IMPACT_PITCH_DEG: i32 = 35;
/// How long around the moment of impact the attitude shows it.
const IMPACT_SHOWN: Duration = Duration::from_millis(250);

#[derive(Debug, Clone, Copy)]
pub(super) struct Motion {
    from: BodyPose,
    to: BodyPose,
    /// Heading change, degrees counter-clockwise (unwrapped: a 180-degree turn has a side).
    turn_deg: f32,
    start: Instant,
    end: Instant,
    /// Body-frame speed while it lasts (forward, left, up), dm/s as the state stream has it.
    speed_dm: [i32; 3],
    /// The motion ends against something.
    impact: bool,
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Body {
    /// Where the drone is once its motion ends (what the world answered).
    pub pose: BodyPose,
    /// Height reached by takeoff.
    pub hover_m: f32,
    pub battery: f32,
    pub motion: Option<Motion>,
    pub last_command: Option<Instant>,
    pub took_off: Option<Instant>,
}

impl Body {
    pub fn new(pose: BodyPose, hover_m: f32, battery: f32) -> Body {
        Body {
            pose,
            hover_m,
            battery,
            motion: None,
            last_command: None,
            took_off: None,
        }
    }

    /// Starts flying from the pose now shown to `to` (turning `turn_deg` on the way) in `secs`.
    pub fn fly_to(&mut self, to: BodyPose, turn_deg: f32, secs: f32, impact: bool) {
        let now = Instant::now();
        let from = self.shown(now);
        let secs = secs.max(0.05);
        let d = from.body_offset(to);
        let dm = |m: f32| (m * 10.0 / secs).round() as i32;
        self.motion = Some(Motion {
            from,
            to,
            turn_deg,
            start: now,
            end: now + Duration::from_secs_f32(secs),
            speed_dm: [dm(d[0]), dm(d[1]), dm(d[2])],
            impact,
        });
        self.pose = to;
    }

    /// Stops where it is, at once (emergency).
    pub fn drop_to(&mut self, to: BodyPose) {
        self.motion = None;
        self.pose = to;
    }

    /// When the current motion is over: its end, or after an impact the drone's recovery
    /// from it (a drone that bounced off a wall answers once it is steady again).
    pub fn busy_until(&self) -> Option<Instant> {
        self.motion.map(|m| {
            m.end
                + if m.impact {
                    IMPACT_SHOWN
                } else {
                    Duration::ZERO
                }
        })
    }

    /// The pose at `now`: part-way along the current motion.
    pub fn shown(&self, now: Instant) -> BodyPose {
        let Some(m) = self.motion.filter(|m| now < m.end) else {
            return self.pose;
        };
        let f = (now - m.start).as_secs_f32() / (m.end - m.start).as_secs_f32().max(1e-6);
        let lerp = |a: f32, b: f32| a + (b - a) * f;
        BodyPose {
            x_m: lerp(m.from.x_m, m.to.x_m),
            y_m: lerp(m.from.y_m, m.to.y_m),
            z_m: lerp(m.from.z_m, m.to.z_m),
            yaw_deg: m.from.yaw_deg + m.turn_deg * f,
        }
    }

    /// One SDK 2.0 state line at `now`; x, y are the position in cm (no mission pad).
    pub fn state_line(&self, flying: bool, now: Instant) -> String {
        let p = self.shown(now);
        let moving = self.motion.filter(|m| now < m.end);
        let [vx, vy, vz] = moving.map_or([0; 3], |m| m.speed_dm);
        let impact = self
            .motion
            .is_some_and(|m| m.impact && now + IMPACT_SHOWN > m.end && now < m.end + IMPACT_SHOWN);
        let pitch = if impact { IMPACT_PITCH_DEG } else { 0 };
        let h = (p.z_m * 100.0).round() as i32;
        let yaw = (-p.yaw_deg).rem_euclid(360.0).round() as i32;
        let yaw = if yaw > 180 { yaw - 360 } else { yaw };
        let time = self
            .took_off
            .filter(|_| flying)
            .map_or(0, |t| t.elapsed().as_secs());
        format!(
            "mid:-1;x:{:.0};y:{:.0};z:-100;mpry:0,0,0;pitch:{pitch};roll:0;yaw:{yaw};vgx:{vx};vgy:{vy};vgz:{vz};templ:62;temph:65;tof:{};h:{h};bat:{:.0};baro:190.37;time:{time};agx:0.00;agy:0.00;agz:-1000.00;\r\n",
            p.x_m * 100.0,
            p.y_m * 100.0,
            h + 10,
            self.battery.floor(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tello::parse_state;

    #[test]
    fn the_state_shows_a_move_in_progress_and_then_its_end() {
        let mut b = Body::new(
            BodyPose {
                z_m: 0.8,
                ..Default::default()
            },
            0.8,
            80.0,
        );
        let to = b.pose.moved(0.5, 0.0, 0.0);
        b.fly_to(to, 0.0, 0.25, false);
        let mid = parse_state(b.state_line(true, Instant::now()).as_bytes()).unwrap();
        assert_eq!((mid.vgx, mid.h, mid.pitch), (20, 80, 0), "2 m/s forward");
        let end = b.motion.unwrap().end + Duration::from_millis(1);
        let after = parse_state(b.state_line(true, end).as_bytes()).unwrap();
        assert_eq!((after.vgx, after.x), (0, Some(50)));

        // A 90-degree clockwise turn halfway: the Tello's yaw (clockwise) shows 45.
        b.fly_to(
            BodyPose {
                yaw_deg: -90.0,
                ..b.pose
            },
            -90.0,
            1.0,
            false,
        );
        let half = b.motion.unwrap().start + Duration::from_millis(500);
        let s = parse_state(b.state_line(true, half).as_bytes()).unwrap();
        assert_eq!(s.yaw, 45);

        b.fly_to(b.pose, 0.0, 0.2, true);
        let hit = b.motion.unwrap().end;
        let s = parse_state(b.state_line(true, hit).as_bytes()).unwrap();
        assert!(s.pitch > 25, "an impact shows in the attitude");
    }
}
