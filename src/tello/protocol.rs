//! The Tello SDK text protocol: commands with their documented ranges checked before they are
//! sent (a bad value is an error here, never a packet), and replies in the units real drones
//! answer in ("15dm", "875mm", "11s", "85~88C").

use std::fmt;

use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum ProtocolError {
    #[error("{what} = {value} is outside the SDK range {lo}..={hi}")]
    OutOfRange {
        what: &'static str,
        value: i32,
        lo: i32,
        hi: i32,
    },
    #[error("the drone answered an error: {0}")]
    Drone(String),
    #[error("cannot parse the reply {0:?}")]
    BadReply(String),
}

/// Values the drone can be asked for (`battery?` and the like).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Query {
    Battery,
    Height,
    Tof,
    Time,
    Speed,
    Temp,
    Baro,
    Wifi,
    Sdk,
    Sn,
}

impl Query {
    fn word(&self) -> &'static str {
        match self {
            Query::Battery => "battery?",
            Query::Height => "height?",
            Query::Tof => "tof?",
            Query::Time => "time?",
            Query::Speed => "speed?",
            Query::Temp => "temp?",
            Query::Baro => "baro?",
            Query::Wifi => "wifi?",
            Query::Sdk => "sdk?",
            Query::Sn => "sn?",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Enter SDK mode; must come first.
    Sdk,
    Takeoff,
    Land,
    /// Stops the motors at once.
    Emergency,
    StreamOn,
    StreamOff,
    Forward(i32),
    Back(i32),
    Left(i32),
    Right(i32),
    Up(i32),
    Down(i32),
    /// Rotate clockwise, degrees.
    Cw(i32),
    Ccw(i32),
    /// Remote-control sticks (left/right, forward/back, up/down, yaw), -100..=100; no reply.
    Rc(i32, i32, i32, i32),
    Read(Query),
}

fn check(what: &'static str, value: i32, lo: i32, hi: i32) -> Result<(), ProtocolError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ProtocolError::OutOfRange {
            what,
            value,
            lo,
            hi,
        })
    }
}

impl Command {
    /// The wire text, after checking the SDK's ranges.
    pub fn to_wire(&self) -> Result<String, ProtocolError> {
        use Command::*;
        let mv = |word: &str, cm: i32| {
            check("distance (cm)", cm, 20, 500).map(|_| format!("{word} {cm}"))
        };
        let turn = |word: &str, deg: i32| {
            check("angle (deg)", deg, 1, 360).map(|_| format!("{word} {deg}"))
        };
        match *self {
            Sdk => Ok("command".into()),
            Takeoff => Ok("takeoff".into()),
            Land => Ok("land".into()),
            Emergency => Ok("emergency".into()),
            StreamOn => Ok("streamon".into()),
            StreamOff => Ok("streamoff".into()),
            Forward(cm) => mv("forward", cm),
            Back(cm) => mv("back", cm),
            Left(cm) => mv("left", cm),
            Right(cm) => mv("right", cm),
            Up(cm) => mv("up", cm),
            Down(cm) => mv("down", cm),
            Cw(d) => turn("cw", d),
            Ccw(d) => turn("ccw", d),
            Rc(a, b, c, d) => {
                for v in [a, b, c, d] {
                    check("rc stick", v, -100, 100)?;
                }
                Ok(format!("rc {a} {b} {c} {d}"))
            }
            Read(q) => Ok(q.word().into()),
        }
    }

    /// Whether the drone answers at all (`rc` never does).
    pub fn expects_reply(&self) -> bool {
        !matches!(self, Command::Rc(..))
    }

    /// Sending it twice does something twice (moves, turns, take-off, landing).
    pub fn is_motion(&self) -> bool {
        use Command::*;
        matches!(
            self,
            Takeoff
                | Land
                | Forward(_)
                | Back(_)
                | Left(_)
                | Right(_)
                | Up(_)
                | Down(_)
                | Cw(_)
                | Ccw(_)
        )
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.to_wire() {
            Ok(s) => f.write_str(&s),
            Err(e) => write!(f, "<invalid: {e}>"),
        }
    }
}

/// A parsed reply.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Ok,
    /// A number in SI units (metres, seconds, percent, degrees C, ...).
    Value(f64),
    /// A range such as a temperature "85~88C".
    Range(f64, f64),
    Text(String),
}

/// Parses a reply: "ok", "error ...", or a value with the unit real drones use.
pub fn parse_reply(raw: &[u8]) -> Result<Reply, ProtocolError> {
    let text = String::from_utf8_lossy(raw)
        .trim_matches(|c: char| c.is_whitespace() || c == '\0')
        .to_string();
    if text.eq_ignore_ascii_case("ok") {
        return Ok(Reply::Ok);
    }
    if text.to_ascii_lowercase().starts_with("error") {
        return Err(ProtocolError::Drone(text));
    }
    if let Some((lo, hi)) = text.split_once('~') {
        let hi = hi.trim_end_matches(['C', 'c']);
        return match (lo.trim().parse::<f64>(), hi.trim().parse::<f64>()) {
            (Ok(a), Ok(b)) => Ok(Reply::Range(a, b)),
            _ => Err(ProtocolError::BadReply(text)),
        };
    }
    let units: [(&str, f64); 7] = [
        ("mm", 1e-3),
        ("cm", 1e-2),
        ("dm", 1e-1),
        ("m", 1.0),
        ("s", 1.0),
        ("C", 1.0),
        ("%", 1.0),
    ];
    for (unit, scale) in units {
        if let Some(num) = text.strip_suffix(unit) {
            if let Ok(v) = num.trim().parse::<f64>() {
                return Ok(Reply::Value(v * scale));
            }
        }
    }
    match text.parse::<f64>() {
        Ok(v) => Ok(Reply::Value(v)),
        Err(_) => Ok(Reply::Text(text)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_format_and_ranges_are_checked() {
        assert_eq!(Command::Forward(50).to_wire().unwrap(), "forward 50");
        assert_eq!(Command::Cw(45).to_wire().unwrap(), "cw 45");
        assert_eq!(
            Command::Rc(0, 10, -5, 100).to_wire().unwrap(),
            "rc 0 10 -5 100"
        );
        assert_eq!(Command::Read(Query::Battery).to_wire().unwrap(), "battery?");
        assert!(matches!(
            Command::Forward(19).to_wire(),
            Err(ProtocolError::OutOfRange { lo: 20, .. })
        ));
        assert!(Command::Up(501).to_wire().is_err());
        assert!(Command::Ccw(0).to_wire().is_err());
        assert!(Command::Cw(361).to_wire().is_err());
        assert!(Command::Rc(0, 0, 101, 0).to_wire().is_err());
        assert!(!Command::Rc(0, 0, 0, 0).expects_reply());
        assert!(Command::Forward(50).is_motion() && !Command::Read(Query::Tof).is_motion());
    }

    #[test]
    fn replies_parse_in_the_units_drones_use() {
        assert_eq!(parse_reply(b"ok\r\n").unwrap(), Reply::Ok);
        assert_eq!(parse_reply(b"15dm").unwrap(), Reply::Value(1.5));
        assert_eq!(parse_reply(b"875mm").unwrap(), Reply::Value(0.875));
        assert_eq!(parse_reply(b"11s").unwrap(), Reply::Value(11.0));
        assert_eq!(parse_reply(b"85~88C").unwrap(), Reply::Range(85.0, 88.0));
        assert_eq!(parse_reply(b"87\r\n").unwrap(), Reply::Value(87.0));
        assert_eq!(
            parse_reply(b"0TQZH77ED00123").unwrap(),
            Reply::Text("0TQZH77ED00123".into())
        );
        assert_eq!(
            parse_reply(b"error Motor stop"),
            Err(ProtocolError::Drone("error Motor stop".into()))
        );
    }
}
