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

/// A free loopback UDP port (free when this returns; tests race only with each other).
pub fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}
