//! `navrl fake-tello`: the emulated Tello in a library environment (or the flat world), serving
//! until Ctrl-C and echoing every command it receives.

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::Result;

use super::SimWorld;
use crate::config::Config;
use crate::interrupt;
use crate::tello::fake::{FakeOptions, FakeTello, FakeWorld, FlatWorld};

/// Runs the emulator until Ctrl-C; `env` "flat" is the endless empty floor.
pub fn serve(
    cfg: &Config,
    env: &str,
    start: usize,
    state_to: SocketAddr,
    opts: FakeOptions,
) -> Result<()> {
    let (w, h) = opts.video_size;
    let world: Box<dyn FakeWorld> = if env == "flat" {
        Box::new(FlatWorld)
    } else {
        Box::new(SimWorld::new(cfg, env, start, w, h)?)
    };
    let video_to = opts.video_to;
    let fake = FakeTello::start_in(state_to, opts, world)?;
    interrupt::install();
    println!(
        "emulated Tello in {env} listening on {}; state to {state_to}, video to {}; Ctrl-C stops",
        fake.addr,
        video_to.map_or("nowhere".into(), |a| a.to_string())
    );
    let mut seen = 0;
    while !interrupt::requested() {
        std::thread::sleep(Duration::from_millis(100));
        let log = fake.log();
        for c in &log.received[seen..] {
            println!("< {c}");
        }
        seen = log.received.len();
    }
    let log = fake.log();
    println!(
        "{} commands, {} moves, {} collisions, {} video frames",
        log.received.len(),
        log.executed.len(),
        log.collisions,
        log.frames_sent
    );
    Ok(())
}
