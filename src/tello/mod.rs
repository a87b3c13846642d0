//! DJI Tello: the SDK text protocol, the state stream, a UDP client with safe timeouts and
//! retries, and an emulator for tests. Knows nothing of burn or the simulator.

mod client;
pub mod fake;
mod motion;
mod protocol;
mod sender;
mod state;
pub mod video;

pub use client::{LinkLost, Tello, TelloConfig};
pub use motion::{Answer, Evidence, Expect, MoveOutcome};
pub use protocol::{parse_reply, Command, ProtocolError, Query, Reply};
pub use sender::SenderFilter;
pub use state::{parse_state, TelloState};
pub use video::{VideoFrame, VideoReceiver, VideoStats};
