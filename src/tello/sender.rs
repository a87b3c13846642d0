//! Who may speak for the drone. Anything on the drone's Wi-Fi (a second Tello in station mode,
//! a laptop, a local process) can send datagrams to the state and video ports; only those from
//! the drone's own address are used. The rest are counted, and each foreign sender is logged
//! once, so a forger is seen without flooding the log.

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The most foreign senders remembered one by one; past that they are only counted, so a
/// flood of spoofed source addresses cannot grow the map.
const REMEMBERED: usize = 256;

/// Accepts datagrams from one address and counts the others.
#[derive(Debug)]
pub struct SenderFilter {
    expect: IpAddr,
    stream: &'static str,
    seen: HashMap<IpAddr, u64>,
    foreign: Arc<AtomicU64>,
}

impl SenderFilter {
    /// A filter for `stream` ("state", "video", "commands") that takes datagrams from `expect`.
    pub fn new(expect: IpAddr, stream: &'static str) -> SenderFilter {
        SenderFilter {
            expect,
            stream,
            seen: HashMap::new(),
            foreign: Arc::default(),
        }
    }

    /// Whether a datagram from `from` is the drone's; a foreign one is counted, and logged the
    /// first time its sender is seen.
    pub fn accept(&mut self, from: SocketAddr) -> bool {
        let ip = canonical(from.ip());
        if ip == canonical(self.expect) {
            return true;
        }
        self.foreign.fetch_add(1, Ordering::Relaxed);
        let known = self.seen.len();
        match self.seen.get_mut(&ip) {
            Some(n) => *n += 1,
            None if known < REMEMBERED => {
                tracing::warn!(
                    "ignoring {} datagrams from {from}: only {} speaks for the drone",
                    self.stream,
                    self.expect
                );
                self.seen.insert(ip, 1);
            }
            None => {}
        }
        false
    }

    /// Datagrams refused so far.
    pub fn foreign(&self) -> u64 {
        self.foreign.load(Ordering::Relaxed)
    }

    /// The refused-datagram count, for a reader on another thread.
    pub fn counter(&self) -> Arc<AtomicU64> {
        self.foreign.clone()
    }
}

/// An IPv4 address seen through a dual-stack socket compares as itself.
fn canonical(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map(IpAddr::V4).unwrap_or(ip),
        v4 => v4,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_drones_address_is_accepted_whatever_its_port() {
        let mut f = SenderFilter::new([127, 0, 0, 1].into(), "state");
        assert!(f.accept(([127, 0, 0, 1], 8889).into()));
        assert!(f.accept(([127, 0, 0, 1], 40000).into()));
        let mapped: IpAddr = "::ffff:127.0.0.1".parse().unwrap();
        assert!(f.accept(SocketAddr::new(mapped, 1)));
        assert!(!f.accept(([127, 0, 0, 2], 8890).into()));
        assert!(!f.accept(([127, 0, 0, 2], 8890).into()));
        assert!(!f.accept(([192, 168, 10, 2], 8890).into()));
        assert_eq!(f.foreign(), 3);
        assert_eq!(f.seen.len(), 2);
    }

    #[test]
    fn a_flood_of_senders_is_counted_without_growing_the_map() {
        let mut f = SenderFilter::new([192, 168, 10, 1].into(), "video");
        for i in 0..10_000u32 {
            let ip = std::net::Ipv4Addr::from(0x0a00_0000 + i);
            assert!(!f.accept(SocketAddr::new(ip.into(), 11111)));
        }
        assert_eq!(f.foreign(), 10_000);
        assert_eq!(f.seen.len(), REMEMBERED);
    }
}
