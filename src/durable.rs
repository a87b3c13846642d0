//! Writes that survive a kill, a crash and a full disk. A file is written beside its target
//! (a sibling named for this process, so two writers never share one), flushed to the disk
//! with `fsync`, renamed over the target, and the folder synced so the rename itself is on
//! disk: a reader sees the old file or the new one, never a torn one. A failed write (ENOSPC
//! among others) removes its sibling and leaves the target as it was.
//!
//! Logs that only grow (JSON lines) are appended instead, each line in one `write`: a kill
//! can cut only the last line short, and their readers skip a last line without its newline
//! ([`complete_lines`]).

use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result};

/// The sibling a write of `path` goes to before its rename.
fn sibling(path: &Path) -> PathBuf {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let mut name = path.file_name().unwrap_or_default().to_owned();
    name.push(format!(
        ".{}-{}.part",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed)
    ));
    path.with_file_name(name)
}

/// The folder `path` is in (`.` for a bare file name).
fn folder(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Syncs a folder, so a rename or a new file in it is on disk.
pub fn sync_folder(dir: &Path) -> Result<()> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("cannot sync the folder {}", dir.display()))
}

/// Replaces `path` with `bytes` in one step (see the module doc).
pub fn write_file(path: impl AsRef<Path>, bytes: impl AsRef<[u8]>) -> Result<()> {
    write_with(path.as_ref(), |f| f.write_all(bytes.as_ref()))
}

/// Replaces `path` with what `fill` writes into the sibling file it is handed.
pub fn write_with(path: &Path, fill: impl FnOnce(&mut File) -> std::io::Result<()>) -> Result<()> {
    let tmp = sibling(path);
    let written = (|| {
        let mut f = OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        fill(&mut f)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    sync_folder(folder(path))
}

/// Makes `dst` a copy of `src` in one step, `src` kept: a hard link where the filesystem
/// has them (nothing is written), else a copy, then the same rename as [`write_file`].
pub fn publish_copy(src: &Path, dst: &Path) -> Result<()> {
    let tmp = sibling(dst);
    let linked = std::fs::hard_link(src, &tmp).or_else(|_| {
        std::fs::copy(src, &tmp)?;
        File::open(&tmp)?.sync_all()
    });
    if let Err(e) = linked.and_then(|_| std::fs::rename(&tmp, dst)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e)
            .with_context(|| format!("cannot copy {} to {}", src.display(), dst.display()));
    }
    sync_folder(folder(dst))
}

/// Appends one line (a newline is added) to `path` in a single write; `sync` also flushes it
/// to the disk.
pub fn append_line(path: &Path, line: &str, sync: bool) -> Result<()> {
    let mut f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    let mut buf = String::with_capacity(line.len() + 1);
    buf.push_str(line);
    buf.push('\n');
    f.write_all(buf.as_bytes())
        .and_then(|_| if sync { f.sync_data() } else { Ok(()) })
        .with_context(|| format!("cannot append to {}", path.display()))
}

/// Flushes an appended log to the disk (a checkpoint's metrics with its state).
pub fn sync_file(path: &Path) -> Result<()> {
    match File::open(path) {
        Ok(f) => f
            .sync_data()
            .with_context(|| format!("cannot sync {}", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("cannot open {}", path.display())),
    }
}

/// The lines of an appended log that were written whole: a last line without its newline
/// (a write cut short by a kill) is left out.
pub fn complete_lines(text: &str) -> impl Iterator<Item = &str> {
    let whole = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    whole.lines()
}

/// Removes the siblings a killed writer left in `dir` (this process's own are in use).
pub fn remove_stale_parts(dir: &Path) -> Result<usize> {
    let own = format!(".{}-", std::process::id());
    let mut removed = 0;
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e).with_context(|| format!("cannot list {}", dir.display())),
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.ends_with(".part") && !name.contains(&own) && std::fs::remove_file(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_replaces_the_file_and_leaves_no_sibling() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state.json");
        write_file(&p, b"one").unwrap();
        write_file(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn a_failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("weights.safetensors");
        write_file(&p, b"good").unwrap();
        let err = write_with(&p, |f| {
            f.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(
            format!("{err:#}").contains("weights.safetensors"),
            "{err:#}"
        );
        assert_eq!(std::fs::read(&p).unwrap(), b"good");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_torn_last_line_is_not_read() {
        assert_eq!(complete_lines("a\nb\nc").collect::<Vec<_>>(), ["a", "b"]);
        assert_eq!(complete_lines("a\n").collect::<Vec<_>>(), ["a"]);
        assert_eq!(complete_lines("half").count(), 0);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("steps.jsonl");
        append_line(&p, "{\"step\":1}", false).unwrap();
        append_line(&p, "{\"step\":2}", true).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(complete_lines(&text).count(), 2);
    }

    #[test]
    fn parts_left_by_a_killed_writer_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("weights.safetensors.1-0.part"), "x").unwrap();
        std::fs::write(dir.path().join("keep.json"), "x").unwrap();
        assert_eq!(remove_stale_parts(dir.path()).unwrap(), 1);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
