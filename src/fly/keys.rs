//! The operator's keyboard during a flight: the terminal in cbreak mode (no line buffering, no
//! echo; Ctrl-C still raises SIGINT), read on a thread; or a script of keys, for tests and
//! rehearsals without a terminal.

use std::collections::VecDeque;
use std::io::{IsTerminal, Read};
use std::sync::mpsc::{self, Receiver};

use rustix::termios::{self, LocalModes, OptionalActions, SpecialCodeIndex, Termios};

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

/// The controlling terminal in cbreak mode (no line buffering, no echo; output processing
/// and Ctrl-C's SIGINT stay as they are), restored on drop. Raw mode, what crossterm offers,
/// would also turn off output processing and signals: the status board's lines and the log's
/// would no longer start at the left margin, and Ctrl-C would no longer be SIGINT.
pub struct TerminalKeys {
    rx: Receiver<Vec<u8>>,
    saved: Option<Termios>,
}

impl TerminalKeys {
    /// None when stdin is not a terminal.
    pub fn open() -> Option<TerminalKeys> {
        let stdin = std::io::stdin();
        if !stdin.is_terminal() {
            return None;
        }
        let saved = termios::tcgetattr(&stdin).ok()?;
        let mut cbreak = saved.clone();
        cbreak.local_modes &= !(LocalModes::ICANON | LocalModes::ECHO);
        cbreak.special_codes[SpecialCodeIndex::VMIN] = 1;
        cbreak.special_codes[SpecialCodeIndex::VTIME] = 0;
        if let Err(e) = termios::tcsetattr(&stdin, OptionalActions::Now, &cbreak) {
            tracing::warn!("the terminal stays line-buffered: {e}");
        }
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
            let _ = termios::tcsetattr(std::io::stdin(), OptionalActions::Now, &t);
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
