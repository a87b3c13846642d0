//! The Tello's camera: raw H.264 in UDP datagrams (1460-byte pieces, a short one ends an
//! access unit) decoded by openh264 on a thread of its own. Only the newest picture is kept:
//! whatever arrived while the decoder was busy is decoded but not converted, and a backlog is
//! cut at its last SPS (a new group of pictures), so a slow consumer never sees old frames.
//! Garbage before the first SPS (a stream joined mid-GOP) is skipped, not an error.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use openh264::decoder::Decoder;
use openh264::formats::YUVSource;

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
    /// Binds `bind` (0.0.0.0:11111 for a real drone) and starts decoding.
    pub fn start(bind: SocketAddr) -> Result<VideoReceiver> {
        let socket = UdpSocket::bind(bind)
            .with_context(|| format!("cannot bind the video socket {bind}"))?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        let addr = socket.local_addr()?;
        let decoder = Decoder::new().context("cannot start the H.264 decoder")?;
        let shared = Arc::new(Shared {
            newest: Mutex::new(None),
            stats: Mutex::new(VideoStats::default()),
            stop: AtomicBool::new(false),
        });
        let s = shared.clone();
        let thread = std::thread::spawn(move || receive_loop(socket, decoder, &s));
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

fn receive_loop(socket: UdpSocket, mut decoder: Decoder, s: &Shared) {
    let mut pending: Vec<u8> = Vec::with_capacity(1 << 20);
    let mut packet = vec![0u8; 65536];
    let mut seen_sps = false;
    let mut seq = 0u64;
    while !s.stop.load(Ordering::Relaxed) {
        let Ok(n) = socket.recv(&mut packet) else {
            continue;
        };
        let mut last_len = n;
        pending.extend_from_slice(&packet[..n]);
        let mut count = (1u64, n as u64);
        // Drain what queued up meanwhile: the newest picture is what matters.
        let _ = socket.set_nonblocking(true);
        while let Ok(m) = socket.recv(&mut packet) {
            pending.extend_from_slice(&packet[..m]);
            last_len = m;
            count.0 += 1;
            count.1 += m as u64;
        }
        let _ = socket.set_nonblocking(false);
        let (units, rest) = split_nals(&pending, last_len < PACKET_BYTES);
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
        let mut local = VideoStats {
            packets: count.0,
            bytes: count.1,
            skipped: first as u64,
            ..Default::default()
        };
        let t0 = Instant::now();
        for (k, &(a, b)) in units.iter().enumerate().skip(first) {
            if types[k] == SPS {
                seen_sps = true;
            }
            if !seen_sps {
                local.skipped += 1;
                continue;
            }
            let last_picture = !types[k + 1..].iter().any(|&t| is_slice(t));
            match decoder.decode(&pending[a..b]) {
                Ok(Some(yuv)) => {
                    local.decoded += 1;
                    if last_picture {
                        let (w, h) = yuv.dimensions();
                        let mut rgb = vec![0u8; w * h * 3];
                        yuv.write_rgb8(&mut rgb);
                        let frame = VideoFrame {
                            width: w as u32,
                            height: h as u32,
                            rgb,
                            seq,
                            decoded_at: Instant::now(),
                        };
                        if let Ok(mut g) = s.newest.lock() {
                            *g = Some(Arc::new(frame));
                        }
                        local.published += 1;
                    }
                    seq += 1;
                }
                Ok(None) => {}
                Err(_) => local.errors += 1,
            }
        }
        local.decode_s = t0.elapsed().as_secs_f64();
        pending.drain(..rest);
        if let Ok(mut st) = s.stats.lock() {
            st.packets += local.packets;
            st.bytes += local.bytes;
            st.decoded += local.decoded;
            st.published += local.published;
            st.errors += local.errors;
            st.skipped += local.skipped;
            st.decode_s += local.decode_s;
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
