//! The operator's keyboard during a flight: the terminal in raw mode (no line buffering, no
//! echo; Ctrl-C still raises SIGINT), read on a thread; or a script of keys, for tests and
//! rehearsals without a terminal.

use std::collections::VecDeque;
use std::io::{IsTerminal, Read};
use std::sync::mpsc::{self, Receiver};

/// What the operator can ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// Take control / give it back to the policy.
    Takeover,
    /// In control: fly this action (0 forward, 1 cw, 2 ccw).
    Action(usize),
    /// Mark a (virtual) crash: the current state ends the episode.
    Crash,
    /// Land and end the flight.
    Land,
    /// Motors off at once.
    Emergency,
}

pub trait KeySource {
    /// The keys pressed since the last call.
    fn poll(&mut self) -> Vec<Key>;
}

fn decode(bytes: &[u8]) -> Vec<Key> {
    let mut keys = vec![];
    let mut i = 0;
    while i < bytes.len() {
        // Arrow keys arrive as ESC [ A..D.
        if bytes[i] == 0x1b && bytes.get(i + 1) == Some(&b'[') {
            match bytes.get(i + 2) {
                Some(b'A') => keys.push(Key::Action(0)),
                Some(b'C') => keys.push(Key::Action(1)),
                Some(b'D') => keys.push(Key::Action(2)),
                _ => {}
            }
            i += 3;
            continue;
        }
        match bytes[i].to_ascii_lowercase() {
            b't' => keys.push(Key::Takeover),
            b'w' => keys.push(Key::Action(0)),
            b'd' => keys.push(Key::Action(1)),
            b'a' => keys.push(Key::Action(2)),
            b'c' => keys.push(Key::Crash),
            b'l' | b'q' => keys.push(Key::Land),
            b'x' | b' ' => keys.push(Key::Emergency),
            _ => {}
        }
        i += 1;
    }
    keys
}

/// The controlling terminal in raw mode, restored on drop.
pub struct TerminalKeys {
    rx: Receiver<Vec<u8>>,
    saved: Option<libc::termios>,
}

impl TerminalKeys {
    /// None when stdin is not a terminal.
    pub fn open() -> Option<TerminalKeys> {
        let stdin = std::io::stdin();
        if !stdin.is_terminal() {
            return None;
        }
        // SAFETY: tcgetattr/tcsetattr on fd 0 with a zeroed, then filled, termios.
        let saved = unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(0, &mut t) != 0 {
                return None;
            }
            let mut raw = t;
            raw.c_lflag &= !(libc::ICANON | libc::ECHO);
            raw.c_cc[libc::VMIN] = 1;
            raw.c_cc[libc::VTIME] = 0;
            libc::tcsetattr(0, libc::TCSANOW, &raw);
            t
        };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 16];
            let mut input = std::io::stdin();
            while let Ok(n) = input.read(&mut buf) {
                if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        Some(TerminalKeys {
            rx,
            saved: Some(saved),
        })
    }
}

impl KeySource for TerminalKeys {
    fn poll(&mut self) -> Vec<Key> {
        let bytes: Vec<u8> = self.rx.try_iter().flatten().collect();
        decode(&bytes)
    }
}

impl Drop for TerminalKeys {
    fn drop(&mut self) {
        if let Some(t) = self.saved.take() {
            // SAFETY: restores the attributes read in `open`.
            unsafe {
                libc::tcsetattr(0, libc::TCSANOW, &t);
            }
        }
    }
}

/// Keys pressed at given flight steps: `"3:t,4:w,5:w,6:t,9:c"` (step:key, keys as on the
/// keyboard). Steps count polls, i.e. loop iterations.
#[derive(Debug, Default)]
pub struct ScriptedKeys {
    script: VecDeque<(u64, Key)>,
    tick: u64,
}

impl ScriptedKeys {
    pub fn parse(text: &str) -> anyhow::Result<ScriptedKeys> {
        let mut script = vec![];
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (step, key) = item
                .split_once(':')
                .ok_or_else(|| anyhow::anyhow!("operator script item {item:?} is not step:key"))?;
            let step: u64 = step
                .parse()
                .map_err(|_| anyhow::anyhow!("operator script: bad step in {item:?}"))?;
            let keys = decode(key.as_bytes());
            if keys.len() != 1 {
                anyhow::bail!("operator script: {key:?} is not one of t w a d c l x");
            }
            script.push((step, keys[0]));
        }
        script.sort_by_key(|&(s, _)| s);
        Ok(ScriptedKeys {
            script: script.into(),
            tick: 0,
        })
    }
}

impl KeySource for ScriptedKeys {
    fn poll(&mut self) -> Vec<Key> {
        let mut out = vec![];
        while self.script.front().is_some_and(|&(s, _)| s <= self.tick) {
            if let Some((_, k)) = self.script.pop_front() {
                out.push(k);
            }
        }
        self.tick += 1;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_arrows_decode_and_scripts_replay_in_order() {
        assert_eq!(
            decode(b"tw\x1b[Cxq"),
            [
                Key::Takeover,
                Key::Action(0),
                Key::Action(1),
                Key::Emergency,
                Key::Land
            ]
        );
        let mut s = ScriptedKeys::parse("2:w, 0:t,2:c").unwrap();
        assert_eq!(s.poll(), [Key::Takeover]);
        assert_eq!(s.poll(), []);
        assert_eq!(s.poll(), [Key::Action(0), Key::Crash]);
        assert!(ScriptedKeys::parse("3:z").is_err());
        assert!(ScriptedKeys::parse("w").is_err());
    }
}
