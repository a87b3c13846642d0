//! Helpers shared by the integration tests.
#![allow(dead_code)]

use navrl::model::AlexNetDuel;

/// Every weight tensor in layer order: 5 convs, then (fc_a, fc_v) for fc6..fc10.
pub fn weights(m: &AlexNetDuel) -> Vec<Vec<f32>> {
    let mut out: Vec<Vec<f32>> = m
        .convs
        .iter()
        .map(|c| c.weight.val().into_data().try_to_vec::<f32>().unwrap())
        .collect();
    for (a, v) in m.adv.iter().zip(&m.val) {
        out.push(a.weight.val().into_data().try_to_vec::<f32>().unwrap());
        out.push(v.weight.val().into_data().try_to_vec::<f32>().unwrap());
    }
    out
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

/// A free loopback UDP port (free when this returns; tests race only with each other).
pub fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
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
