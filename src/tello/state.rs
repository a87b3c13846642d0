//! The state stream (UDP 8890): "key:value;...;\r\n", SDK 1.3 and 2.0 (mission-pad fields).

use std::time::Instant;

#[derive(Debug, Clone, PartialEq)]
pub struct TelloState {
    pub pitch: i32,
    pub roll: i32,
    pub yaw: i32,
    /// Speeds in dm/s.
    pub vgx: i32,
    pub vgy: i32,
    pub vgz: i32,
    pub templ: i32,
    pub temph: i32,
    /// Time-of-flight distance to the ground, cm.
    pub tof: i32,
    /// Height, cm.
    pub h: i32,
    /// Battery, percent.
    pub bat: i32,
    pub baro: f32,
    /// Motor-on time, s.
    pub time: i32,
    pub agx: f32,
    pub agy: f32,
    pub agz: f32,
    /// SDK 2.0: mission pad id (-1 none) and position relative to it, cm.
    pub mid: Option<i32>,
    pub x: Option<i32>,
    pub y: Option<i32>,
    pub z: Option<i32>,
    /// When this sample arrived.
    pub received: Instant,
}

/// Parses one state datagram; None when it is not a state line at all.
pub fn parse_state(raw: &[u8]) -> Option<TelloState> {
    let text = std::str::from_utf8(raw).ok()?;
    let mut s = TelloState {
        pitch: 0,
        roll: 0,
        yaw: 0,
        vgx: 0,
        vgy: 0,
        vgz: 0,
        templ: 0,
        temph: 0,
        tof: 0,
        h: 0,
        bat: 0,
        baro: 0.0,
        time: 0,
        agx: 0.0,
        agy: 0.0,
        agz: 0.0,
        mid: None,
        x: None,
        y: None,
        z: None,
        received: Instant::now(),
    };
    let mut seen = 0;
    for field in text.trim().split(';').filter(|f| !f.is_empty()) {
        let (k, v) = field.split_once(':')?;
        let i = || v.trim().parse::<i32>().ok();
        let f = || v.trim().parse::<f32>().ok();
        match k.trim() {
            "pitch" => s.pitch = i()?,
            "roll" => s.roll = i()?,
            "yaw" => s.yaw = i()?,
            "vgx" => s.vgx = i()?,
            "vgy" => s.vgy = i()?,
            "vgz" => s.vgz = i()?,
            "templ" => s.templ = i()?,
            "temph" => s.temph = i()?,
            "tof" => s.tof = i()?,
            "h" => s.h = i()?,
            "bat" => s.bat = i()?,
            "baro" => s.baro = f()?,
            "time" => s.time = i()?,
            "agx" => s.agx = f()?,
            "agy" => s.agy = f()?,
            "agz" => s.agz = f()?,
            "mid" => s.mid = i(),
            "x" => s.x = i(),
            "y" => s.y = i(),
            "z" => s.z = i(),
            _ => continue, // "mpry" and future fields
        }
        seen += 1;
    }
    (seen >= 10).then_some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sdk13_and_sdk20_state_lines() {
        let v13 = b"pitch:0;roll:-1;yaw:87;vgx:0;vgy:0;vgz:0;templ:62;temph:65;tof:10;h:0;bat:87;baro:190.37;time:0;agx:-4.00;agy:12.00;agz:-999.00;\r\n";
        let s = parse_state(v13).unwrap();
        assert_eq!((s.yaw, s.bat, s.tof, s.mid), (87, 87, 10, None));
        assert!((s.baro - 190.37).abs() < 1e-4 && (s.agz + 999.0).abs() < 1e-4);
        let v20 = b"mid:-1;x:-100;y:-100;z:-100;mpry:0,0,0;pitch:1;roll:0;yaw:-12;vgx:0;vgy:0;vgz:0;templ:70;temph:72;tof:65;h:50;bat:64;baro:191.02;time:12;agx:5.00;agy:-3.00;agz:-1000.00;\r\n";
        let s = parse_state(v20).unwrap();
        assert_eq!((s.mid, s.x, s.h, s.time), (Some(-1), Some(-100), 50, 12));
        assert!(parse_state(b"ok").is_none());
        assert!(parse_state(b"pitch:x;roll:0").is_none());
    }
}
