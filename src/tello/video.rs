//! The Tello's camera: raw H.264 in UDP datagrams (1460-byte pieces, a short one ends an
//! access unit) decoded by openh264 on a thread of its own. Only the newest picture is kept:
//! whatever arrived while the decoder was busy is decoded but not converted, and a backlog is
//! cut at its last SPS (a new group of pictures), so a slow consumer never sees old frames.
//! Garbage before the first SPS (a stream joined mid-GOP) is skipped, not an error.

use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use openh264::decoder::Decoder;
use openh264::formats::YUVSource;

use super::sender::SenderFilter;

/// The size of the Tello's video datagrams; a shorter one ends an access unit.
pub const PACKET_BYTES: usize = 1460;

/// A decoded camera picture.
#[derive(Debug, Clone)]
pub struct VideoFrame {
    pub width: u32,
    pub height: u32,
    /// RGB, 3 bytes per pixel, row 0 at the top.
    pub rgb: Vec<u8>,
    /// Pictures decoded before this one (0 for the first).
    pub seq: u64,
    pub decoded_at: Instant,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct VideoStats {
    pub packets: u64,
    pub bytes: u64,
    /// Pictures decoded (converted or not).
    pub decoded: u64,
    /// Pictures converted to RGB and published.
    pub published: u64,
    /// NAL units the decoder rejected (tolerated: the stream recovers at the next SPS).
    pub errors: u64,
    /// NAL units skipped because no SPS had arrived yet, or cut from a backlog.
    pub skipped: u64,
    /// Seconds spent in the decoder and the YUV to RGB conversion.
    pub decode_s: f64,
    /// Datagrams refused because another sender than the drone sent them.
    pub foreign: u64,
}

struct Shared {
    newest: Mutex<Option<Arc<VideoFrame>>>,
    stats: Mutex<VideoStats>,
    stop: AtomicBool,
}

/// Receives and decodes the stream until dropped.
pub struct VideoReceiver {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub addr: SocketAddr,
}

impl VideoReceiver {
    /// Binds `bind` (0.0.0.0:11111 for a real drone) and starts decoding the datagrams sent
    /// from `drone` (the drone's IP address); others are counted in `foreign` and dropped.
    pub fn start(bind: SocketAddr, drone: IpAddr) -> Result<VideoReceiver> {
        let socket = UdpSocket::bind(bind)
            .with_context(|| format!("cannot bind the video socket {bind}"))?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        let addr = socket.local_addr()?;
        let stream = Reassembler::new()?;
        let senders = SenderFilter::new(drone, "video");
        let shared = Arc::new(Shared {
            newest: Mutex::new(None),
            stats: Mutex::new(VideoStats::default()),
            stop: AtomicBool::new(false),
        });
        let s = shared.clone();
        let thread = std::thread::spawn(move || receive_loop(socket, stream, senders, &s));
        Ok(VideoReceiver {
            shared,
            thread: Some(thread),
            addr,
        })
    }

    /// The newest picture, if any arrived.
    pub fn newest(&self) -> Option<Arc<VideoFrame>> {
        self.shared.newest.lock().ok().and_then(|g| g.clone())
    }

    /// Waits up to `timeout` for the newest picture to satisfy `wanted`.
    pub fn wait_until(
        &self,
        timeout: Duration,
        wanted: impl Fn(&VideoFrame) -> bool,
    ) -> Option<Arc<VideoFrame>> {
        let t0 = Instant::now();
        loop {
            if let Some(f) = self.newest().filter(|f| wanted(f)) {
                return Some(f);
            }
            if t0.elapsed() >= timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    pub fn stats(&self) -> VideoStats {
        self.shared.stats.lock().map(|s| *s).unwrap_or_default()
    }
}

impl Drop for VideoReceiver {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// H.264 NAL unit type of a unit that starts with a start code.
fn nal_type(nal: &[u8]) -> u8 {
    let body = if nal.starts_with(&[0, 0, 0, 1]) {
        &nal[4..]
    } else {
        &nal[3.min(nal.len())..]
    };
    body.first().map_or(0, |b| b & 0x1f)
}

const SPS: u8 = 7;

fn is_slice(t: u8) -> bool {
    t == 1 || t == 5
}

/// Splits `buf` at its start codes; every unit but the last is complete, and the last is too
/// when `ends_unit`. Returns the complete units' ranges and the index where the rest begins.
fn split_nals(buf: &[u8], ends_unit: bool) -> (Vec<(usize, usize)>, usize) {
    let mut starts = vec![];
    let mut i = 0;
    while i + 3 <= buf.len() {
        if buf[i] == 0 && buf[i + 1] == 0 && buf[i + 2] == 1 {
            // Include the leading zero of a 4-byte start code.
            starts.push(if i > 0 && buf[i - 1] == 0 { i - 1 } else { i });
            i += 3;
        } else {
            i += 1;
        }
    }
    let mut units = vec![];
    for w in starts.windows(2) {
        units.push((w[0], w[1]));
    }
    let rest = match starts.last() {
        Some(&last) if ends_unit => {
            units.push((last, buf.len()));
            buf.len()
        }
        Some(&last) => last,
        // No start code at all: garbage; keep the bytes a split start code could begin with.
        None => buf.len().saturating_sub(2),
    };
    (units, rest)
}

/// The most bytes of one unfinished NAL unit kept while its end has not come: a Tello
/// I-frame is well under 1 MB, and a stream that never ends a unit (garbage, a forger) must
/// not grow the buffer without bound.
pub const MAX_PENDING: usize = 4 << 20;
/// The largest picture converted to RGB (a forged SPS may claim any size; the Tello's is
/// 960 x 720).
pub const MAX_PIXELS: usize = 4096 * 2304;

/// Datagrams in, pictures out: NAL units reassembled across datagrams and decoded.
pub struct Reassembler {
    decoder: Decoder,
    pending: Vec<u8>,
    seen_sps: bool,
    seq: u64,
}

impl Reassembler {
    pub fn new() -> Result<Reassembler> {
        Ok(Reassembler {
            decoder: Decoder::new().context("cannot start the H.264 decoder")?,
            pending: Vec::with_capacity(1 << 20),
            seen_sps: false,
            seq: 0,
        })
    }

    /// Takes the datagrams that arrived together and decodes the complete units among them;
    /// `publish` gets the newest picture, if any was decoded.
    pub fn feed<'p>(
        &mut self,
        packets: impl IntoIterator<Item = &'p [u8]>,
        mut publish: impl FnMut(VideoFrame),
    ) -> VideoStats {
        let mut local = VideoStats::default();
        let mut last_len = PACKET_BYTES;
        for p in packets {
            self.pending.extend_from_slice(p);
            last_len = p.len();
            local.packets += 1;
            local.bytes += p.len() as u64;
        }
        let (units, rest) = split_nals(&self.pending, last_len < PACKET_BYTES);
        let pending = &self.pending;
        let types: Vec<u8> = units
            .iter()
            .map(|&(a, b)| nal_type(&pending[a..b]))
            .collect();
        // A backlog with a new SPS in it: everything before that SPS is superseded.
        let first = types
            .iter()
            .rposition(|&t| t == SPS)
            .filter(|&k| types[..k].iter().filter(|&&t| is_slice(t)).count() > 1)
            .unwrap_or(0);
        local.skipped = first as u64;
        let t0 = Instant::now();
        for (k, &(a, b)) in units.iter().enumerate().skip(first) {
            if types[k] == SPS {
                self.seen_sps = true;
            }
            if !self.seen_sps {
                local.skipped += 1;
                continue;
            }
            let last_picture = !types[k + 1..].iter().any(|&t| is_slice(t));
            match self.decoder.decode(&pending[a..b]) {
                Ok(Some(yuv)) => {
                    local.decoded += 1;
                    let (w, h) = yuv.dimensions();
                    if w.saturating_mul(h) > MAX_PIXELS {
                        local.errors += 1;
                    } else if last_picture {
                        let mut rgb = vec![0u8; w * h * 3];
                        yuv.write_rgb8(&mut rgb);
                        publish(VideoFrame {
                            width: w as u32,
                            height: h as u32,
                            rgb,
                            seq: self.seq,
                            decoded_at: Instant::now(),
                        });
                        local.published += 1;
                    }
                    self.seq += 1;
                }
                Ok(None) => {}
                Err(_) => local.errors += 1,
            }
        }
        local.decode_s = t0.elapsed().as_secs_f64();
        self.pending.drain(..rest);
        if self.pending.len() > MAX_PENDING {
            local.skipped += 1;
            self.pending.clear();
        }
        local
    }
}

fn receive_loop(socket: UdpSocket, mut stream: Reassembler, mut senders: SenderFilter, s: &Shared) {
    let mut packets: Vec<Vec<u8>> = vec![];
    let mut packet = vec![0u8; 65536];
    while !s.stop.load(Ordering::Relaxed) {
        packets.clear();
        let Ok((n, from)) = socket.recv_from(&mut packet) else {
            continue;
        };
        if senders.accept(from) {
            packets.push(packet[..n].to_vec());
        }
        // Drain what queued up meanwhile: the newest picture is what matters.
        let _ = socket.set_nonblocking(true);
        while let Ok((m, from)) = socket.recv_from(&mut packet) {
            if senders.accept(from) {
                packets.push(packet[..m].to_vec());
            }
        }
        let _ = socket.set_nonblocking(false);
        if packets.is_empty() {
            continue;
        }
        let local = stream.feed(packets.iter().map(Vec::as_slice), |frame| {
            if let Ok(mut g) = s.newest.lock() {
                *g = Some(Arc::new(frame));
            }
        });
        if let Ok(mut st) = s.stats.lock() {
            st.packets += local.packets;
            st.bytes += local.bytes;
            st.decoded += local.decoded;
            st.published += local.published;
            st.errors += local.errors;
            st.skipped += local.skipped;
            st.decode_s += local.decode_s;
            st.foreign = senders.foreign();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_split_at_start_codes_and_the_tail_waits_for_its_end() {
        let buf = [
            0, 0, 0, 1, 0x67, 9, 9, 0, 0, 1, 0x68, 8, 0, 0, 0, 1, 0x65, 7, 7,
        ];
        let (u, rest) = split_nals(&buf, false);
        assert_eq!(u, vec![(0, 7), (7, 12)]);
        assert_eq!(rest, 12);
        assert_eq!(nal_type(&buf[0..7]), 7);
        assert_eq!(nal_type(&buf[7..12]), 8);
        let (u, rest) = split_nals(&buf, true);
        assert_eq!(u.last(), Some(&(12, buf.len())));
        assert_eq!(nal_type(&buf[12..]), 5);
        assert_eq!(rest, buf.len());
        assert_eq!(split_nals(&[1, 2, 3, 4], true), (vec![], 2));
    }
}
