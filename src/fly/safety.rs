//! What ends a flight, and the guard that makes every ending a landing: the guard lands the
//! drone when it is dropped, so an error, an early return or a panic unwinding through the
//! flight loop still sends `land`.

use std::time::{Duration, Instant};

use crate::config::FlyConfig;
use crate::interrupt;
use crate::tello::{Command, LinkLost, Query, Reply, Tello};

#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    Operator,
    Interrupted,
    LowBattery(f64),
    MaxTime(Duration),
    LinkLost(Duration),
    StepBudget,
    Episodes,
    /// A crash stopped the motors and `fly.retakeoff` is off.
    Grounded,
    /// The policy or the learner failed (an error or a panic); the message says which.
    Failure(String),
    Emergency,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::Operator => write!(f, "the operator landed"),
            StopReason::Interrupted => write!(f, "Ctrl-C"),
            StopReason::LowBattery(b) => write!(f, "low battery ({b:.0}%)"),
            StopReason::MaxTime(t) => write!(f, "maximum flight time ({:.0} s)", t.as_secs_f64()),
            StopReason::LinkLost(t) => {
                write!(f, "link lost (no state for {:.1} s)", t.as_secs_f64())
            }
            StopReason::StepBudget => write!(f, "step budget reached"),
            StopReason::Episodes => write!(f, "episode budget reached"),
            StopReason::Grounded => {
                write!(f, "a crash that stopped the motors (fly.retakeoff = false)")
            }
            StopReason::Failure(m) => write!(f, "failure: {m}"),
            StopReason::Emergency => write!(f, "emergency stop"),
        }
    }
}

/// Whether an error from the flight loop is the link's: the client's own verdict, or a
/// failure while the state stream is quiet.
pub fn is_link_lost(e: &anyhow::Error, tello: &Tello) -> bool {
    e.downcast_ref::<LinkLost>().is_some() || tello.link_lost()
}

/// The checks made before every step.
pub fn check(tello: &Tello, cfg: &FlyConfig, airborne_since: Instant) -> Option<StopReason> {
    if interrupt::requested() {
        return Some(StopReason::Interrupted);
    }
    if tello.link_lost() {
        return Some(StopReason::LinkLost(tello.link_age().unwrap_or_default()));
    }
    if let Some(s) = tello.state() {
        if (s.bat as u32) < cfg.min_battery {
            return Some(StopReason::LowBattery(s.bat as f64));
        }
    }
    let t = airborne_since.elapsed();
    (t > Duration::from_secs(cfg.max_flight_s)).then_some(StopReason::MaxTime(t))
}

/// The battery as the drone reports it (a query, then the state stream).
pub fn battery(tello: &Tello) -> Option<f64> {
    match tello.send(Command::Read(Query::Battery)) {
        Ok(Reply::Value(v)) => Some(v),
        _ => tello.state().map(|s| s.bat as f64),
    }
}

/// Lands on drop unless already landed (or stopped by `emergency`).
pub struct Airborne<'a> {
    tello: &'a Tello,
    flying: bool,
    pub since: Instant,
}

impl<'a> Airborne<'a> {
    /// Takes off; the guard exists only once the drone is in the air.
    pub fn take_off(tello: &'a Tello) -> anyhow::Result<Airborne<'a>> {
        // A takeoff whose reply is lost may still have happened: the guard lands either way.
        let guard = Airborne {
            tello,
            flying: true,
            since: Instant::now(),
        };
        tello.send(Command::Takeoff)?;
        Ok(guard)
    }

    /// Lands; true once the state stream shows the drone on the ground (whatever the reply:
    /// a drone already down after a crash may answer an error). False when nothing confirms
    /// it (the Tello lands by itself 15 s after the last command it heard).
    pub fn land(&mut self) -> bool {
        if !self.flying {
            return true;
        }
        self.flying = false;
        let why = match self.tello.fly_move(Command::Land) {
            Ok(o) if o.evidence.on_ground || self.tello.wait_on_ground() => return true,
            Ok(o) => format!(
                "it answered {:?} and the state does not show it on the ground",
                o.answer
            ),
            Err(e) => format!("{e:#}"),
        };
        tracing::error!(
            "land was not confirmed: {why}; the Tello lands by itself 15 s after the last command it received"
        );
        false
    }

    pub fn emergency(&mut self) {
        self.tello.emergency();
        self.flying = false;
    }
}

impl Drop for Airborne<'_> {
    fn drop(&mut self) {
        if self.flying {
            tracing::warn!("the flight ended abnormally: landing");
            self.land();
        }
    }
}
