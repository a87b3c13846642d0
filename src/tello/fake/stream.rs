//! The emulator's camera stream: frames encoded by openh264 (an IDR with SPS/PPS every
//! second, so a late or lossy receiver recovers) and sent in the Tello's 1460-byte datagrams.

use std::net::{SocketAddr, UdpSocket};

use anyhow::{Context, Result};
use openh264::encoder::{
    Encoder, EncoderConfig, FrameRate, IntraFramePeriod, QpRange, RateControlMode,
};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use openh264::OpenH264API;

use crate::tello::video::PACKET_BYTES;

/// The stream's encoder: a constant quality (no frame skipping, and no rate-control warnings
/// on stderr) and an IDR every second.
fn encoder(fps: f32) -> Result<Encoder> {
    let config = EncoderConfig::new()
        .rate_control_mode(RateControlMode::Off)
        .qp(QpRange::new(20, 30))
        .max_frame_rate(FrameRate::from_hz(fps))
        .skip_frames(false)
        .intra_frame_period(IntraFramePeriod::from_num_frames(
            fps.round().max(1.0) as u32
        ));
    Encoder::with_api_config(OpenH264API::from_source(), config)
        .context("cannot start the H.264 encoder")
}

/// The bytes the emulator streams for `frames` RGB pictures of `width` x `height` (a grey
/// ramp that moves): what a receiver reassembles, for tests and fuzzing seeds.
pub fn encoded_stream(width: u32, height: u32, frames: usize) -> Result<Vec<u8>> {
    let mut enc = encoder(30.0)?;
    let mut out = vec![];
    for k in 0..frames {
        let rgb: Vec<u8> = (0..(width * height * 3) as usize)
            .map(|i| ((i / 3 + k * 7) % 251) as u8)
            .collect();
        let yuv =
            YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (width as usize, height as usize)));
        enc.encode(&yuv)
            .context("encoding a frame")?
            .write_vec(&mut out);
    }
    Ok(out)
}

pub struct StreamSender {
    encoder: Encoder,
    socket: UdpSocket,
    to: SocketAddr,
    bitstream: Vec<u8>,
}

impl StreamSender {
    pub fn new(to: SocketAddr, fps: f32) -> Result<StreamSender> {
        let encoder = encoder(fps)?;
        let socket = UdpSocket::bind("127.0.0.1:0").context("binding the video sender")?;
        Ok(StreamSender {
            encoder,
            socket,
            to,
            bitstream: Vec::with_capacity(1 << 18),
        })
    }

    /// Encodes one RGB frame and sends it; returns the bytes sent.
    pub fn send(&mut self, rgb: &[u8], width: u32, height: u32) -> Result<usize> {
        let yuv =
            YUVBuffer::from_rgb8_source(RgbSliceU8::new(rgb, (width as usize, height as usize)));
        let encoded = self.encoder.encode(&yuv).context("encoding a frame")?;
        self.bitstream.clear();
        encoded.write_vec(&mut self.bitstream);
        for chunk in self.bitstream.chunks(PACKET_BYTES) {
            // A full receive buffer drops a datagram, as Wi-Fi would: the decoder recovers.
            let _ = self.socket.send_to(chunk, self.to);
        }
        Ok(self.bitstream.len())
    }
}
