//! TensorBoard event files, written from the format's definition (no TensorFlow): a file of
//! records, each `length (u64 LE) | masked CRC-32C of the length | data | masked CRC-32C of
//! the data`, the data an `Event` protobuf (wall time, step, and a `Summary` of tagged scalar
//! or PNG image values). The first record names the format (`brain.Event:2`). A reader stops
//! at the first record whose length or checksum is wrong, so a write cut short by a kill
//! loses only itself; [`EventFile::open`] cuts such a tail, and a resumed run first drops
//! the events past its checkpoint ([`EventFile::keep_until`]) so its step axis never runs back.

use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};

use crate::durable;
use crate::wire::Message;

/// The masked CRC-32C TensorBoard stores (rotated and offset, so a CRC of data that holds
/// CRCs is not trivially zero).
fn masked_crc(bytes: &[u8]) -> u32 {
    let c = crc32c::crc32c(bytes);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// A summary value: a scalar or a PNG picture.
pub enum Value<'a> {
    Scalar(f32),
    Png {
        width: u32,
        height: u32,
        png: &'a [u8],
    },
}

/// An `Event` (wall time 1, step 2, summary 5) with a `Summary` of one tagged `Value` (tag 1,
/// simple_value 2, image 4: height 1, width 2, colorspace 3, encoded PNG 4).
fn event(wall: f64, step: u64, tag: &str, value: &Value) -> Vec<u8> {
    let v = Message::new().string(1, tag);
    let v = match value {
        Value::Scalar(x) => v.float(2, *x),
        Value::Png { width, height, png } => {
            let img = Message::new()
                .int(1, *height as i64)
                .int(2, *width as i64)
                .int(3, 3)
                .bytes(4, png);
            v.message(4, &img)
        }
    };
    let summary = Message::new().message(1, &v);
    Message::new()
        .double(1, wall)
        .int(2, step as i64)
        .message(5, &summary)
        .into_bytes()
}

fn version_event(wall: f64) -> Vec<u8> {
    Message::new()
        .double(1, wall)
        .string(3, "brain.Event:2")
        .into_bytes()
}

/// One record as it is written to the file.
fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut r = Vec::with_capacity(data.len() + 16);
    r.extend_from_slice(&len);
    r.extend_from_slice(&masked_crc(&len).to_le_bytes());
    r.extend_from_slice(data);
    r.extend_from_slice(&masked_crc(data).to_le_bytes());
    r
}

/// The whole records at the start of `bytes` (their data), and where the first torn or
/// corrupt one begins.
pub fn records(bytes: &[u8]) -> (Vec<&[u8]>, usize) {
    let mut out = vec![];
    let mut at = 0;
    while let Some(head) = bytes.get(at..at + 12) {
        let len = u64::from_le_bytes(head[..8].try_into().unwrap_or_default());
        let crc = u32::from_le_bytes(head[8..12].try_into().unwrap_or_default());
        if crc != masked_crc(&head[..8]) {
            break;
        }
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|n| (at + 12).checked_add(n))
            .filter(|&e| e + 4 <= bytes.len())
        else {
            break;
        };
        let data = &bytes[at + 12..end];
        let crc = u32::from_le_bytes(bytes[end..end + 4].try_into().unwrap_or_default());
        if crc != masked_crc(data) {
            break;
        }
        out.push(data);
        at = end + 4;
    }
    (out, at)
}

/// A protobuf field as [`fields`] reads it.
enum Field<'a> {
    Varint(u64),
    Fixed32([u8; 4]),
    Fixed64,
    Bytes(&'a [u8]),
}

/// The fields of a protobuf message: enough of protobuf to read back what [`event`] writes.
fn fields(mut b: &[u8]) -> Option<Vec<(u64, Field<'_>)>> {
    let mut out = vec![];
    while !b.is_empty() {
        let (k, n) = read_varint(b)?;
        b = &b[n..];
        let f = match k & 7 {
            0 => {
                let (v, n) = read_varint(b)?;
                b = &b[n..];
                Field::Varint(v)
            }
            1 => {
                b = b.get(8..)?;
                Field::Fixed64
            }
            5 => {
                let v = b.get(..4)?.try_into().ok()?;
                b = &b[4..];
                Field::Fixed32(v)
            }
            2 => {
                let (len, n) = read_varint(b)?;
                let end = n.checked_add(usize::try_from(len).ok()?)?;
                let v = b.get(n..end)?;
                b = &b[end..];
                Field::Bytes(v)
            }
            _ => return None,
        };
        out.push((k >> 3, f));
    }
    Some(out)
}

/// An event's step (field 2), if it has one.
pub fn step_of(event: &[u8]) -> Option<u64> {
    fields(event)?.into_iter().find_map(|(k, f)| match (k, f) {
        (2, Field::Varint(v)) => Some(v),
        _ => None,
    })
}

/// One value of an event, read back: its step, tag, and the scalar (None: an image).
#[derive(Debug, Clone, PartialEq)]
pub struct Read {
    pub step: u64,
    pub tag: String,
    pub scalar: Option<f32>,
}

/// Every summary value in an event file's bytes, in file order, up to a torn record.
pub fn read_values(bytes: &[u8]) -> Vec<Read> {
    let mut out = vec![];
    for e in records(bytes).0 {
        let Some(fs) = fields(e) else { continue };
        let step = step_of(e).unwrap_or(0);
        for (_, summary) in fs.iter().filter(|(k, _)| *k == 5) {
            let Field::Bytes(summary) = summary else {
                continue;
            };
            for (_, v) in fields(summary).unwrap_or_default() {
                let Field::Bytes(v) = v else { continue };
                let mut r = Read {
                    step,
                    tag: String::new(),
                    scalar: None,
                };
                for (k, f) in fields(v).unwrap_or_default() {
                    match (k, f) {
                        (1, Field::Bytes(t)) => r.tag = String::from_utf8_lossy(t).into_owned(),
                        (2, Field::Fixed32(x)) => r.scalar = Some(f32::from_le_bytes(x)),
                        _ => {}
                    }
                }
                out.push(r);
            }
        }
    }
    out
}

fn read_varint(b: &[u8]) -> Option<(u64, usize)> {
    let mut v = 0u64;
    for (i, &byte) in b.iter().enumerate().take(10) {
        v |= ((byte & 0x7f) as u64) << (7 * i);
        if byte & 0x80 == 0 {
            return Some((v, i + 1));
        }
    }
    None
}

/// How event files' names begin (TensorBoard finds them by it).
pub const EVENTS_PREFIX: &str = "events.out.tfevents.";

/// A run's event file, appended as the run goes.
pub struct EventFile {
    path: PathBuf,
    file: File,
}

impl EventFile {
    /// The event file in `dir` (the newest `events.out.tfevents.*`), created when there is
    /// none; a torn last record is cut off.
    pub fn open(dir: &Path) -> Result<EventFile> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = match existing(dir)? {
            Some(p) => p,
            None => {
                let host = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
                let host = host.trim();
                let p = dir.join(format!(
                    "{EVENTS_PREFIX}{}.{}",
                    wall() as u64,
                    if host.is_empty() { "navrl" } else { host }
                ));
                durable::write_file(&p, record(&version_event(wall())))?;
                p
            }
        };
        let bytes =
            std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let (_, whole) = records(&bytes);
        if whole < bytes.len() {
            durable::write_file(&path, &bytes[..whole])?;
        }
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        Ok(EventFile { path, file })
    }

    /// A new event file in `dir`, the ones there removed (a flight's steps start at 0).
    pub fn fresh(dir: &Path) -> Result<EventFile> {
        while let Some(old) = existing(dir)? {
            std::fs::remove_file(&old)
                .with_context(|| format!("cannot remove {}", old.display()))?;
        }
        EventFile::open(dir)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Drops every event past `step` (a resumed run redoes those steps).
    pub fn keep_until(&mut self, step: u64) -> Result<()> {
        let bytes = std::fs::read(&self.path)
            .with_context(|| format!("cannot read {}", self.path.display()))?;
        let (events, _) = records(&bytes);
        let kept: Vec<u8> = events
            .iter()
            .filter(|e| step_of(e).is_none_or(|s| s <= step))
            .flat_map(|e| record(e))
            .collect();
        if kept.len() != bytes.len() {
            durable::write_file(&self.path, kept)?;
            self.file = OpenOptions::new()
                .append(true)
                .open(&self.path)
                .with_context(|| format!("cannot open {}", self.path.display()))?;
        }
        Ok(())
    }

    /// Appends one tagged value at `step` (one `write`, so a kill tears at most this one).
    pub fn add(&mut self, step: u64, tag: &str, value: Value) -> Result<()> {
        self.file
            .write_all(&record(&event(wall(), step, tag, &value)))
            .with_context(|| format!("cannot append to {}", self.path.display()))
    }

    /// Flushes what was appended to the disk.
    pub fn sync(&self) -> Result<()> {
        self.file
            .sync_data()
            .with_context(|| format!("cannot sync {}", self.path.display()))
    }
}

/// The event files in `dir`, oldest name first (none when `dir` does not exist).
pub fn event_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(e).with_context(|| format!("cannot list {}", dir.display())),
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(EVENTS_PREFIX))
        })
        .collect();
    found.sort();
    Ok(found)
}

/// The newest event file in `dir`.
fn existing(dir: &Path) -> Result<Option<PathBuf>> {
    Ok(event_files(dir)?.pop())
}

fn wall() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_masked_crc_is_tensorflows() {
        // crc32c("") = 0, masked: the offset alone; crc32c("123456789") = 0xe3069283.
        assert_eq!(masked_crc(b""), 0xa282_ead8);
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(
            masked_crc(b"123456789"),
            0xe306_9283u32.rotate_right(15).wrapping_add(0xa282_ead8)
        );
    }

    #[test]
    fn records_read_back_and_a_torn_tail_is_cut() {
        let dir = tempfile::tempdir().unwrap();
        let mut f = EventFile::open(dir.path()).unwrap();
        for step in [10, 20, 30] {
            f.add(step, "train/loss", Value::Scalar(step as f32 / 10.0))
                .unwrap();
        }
        let path = f.path().to_path_buf();
        drop(f);
        let bytes = std::fs::read(&path).unwrap();
        let (events, whole) = records(&bytes);
        assert_eq!(whole, bytes.len());
        let steps: Vec<Option<u64>> = events.iter().map(|e| step_of(e)).collect();
        assert_eq!(steps, [None, Some(10), Some(20), Some(30)]);

        // A kill mid-write: half a record at the end.
        let mut torn = bytes.clone();
        torn.extend_from_slice(&record(&event(0.0, 40, "x", &Value::Scalar(1.0)))[..9]);
        std::fs::write(&path, &torn).unwrap();
        let mut f = EventFile::open(dir.path()).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), bytes, "the torn tail is cut");
        f.keep_until(20).unwrap();
        f.add(21, "train/loss", Value::Scalar(0.5)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let steps: Vec<Option<u64>> = records(&bytes).0.iter().map(|e| step_of(e)).collect();
        assert_eq!(steps, [None, Some(10), Some(20), Some(21)]);
    }
}
