//! A claim on a run directory, so tasks on machines that share a filesystem never train the
//! same run at once.
//!
//! A claim is a file `<run>.claim.<generation>` naming its holder and a token unique to it;
//! the highest generation is the claim in force. Its modification time is a heartbeat that a
//! thread refreshes while the claim is held. A claim not refreshed for `stale` belonged to a
//! killed task; it is taken over by creating the next generation with `create_new`, so of two
//! tasks that find the same stale claim exactly one wins (the other's create fails and it
//! sees a fresh claim), and nobody removes a file to take over. The winner then removes the
//! generations below its own; a holder releases only the file that still holds its token.
//! A released claim's file is gone, so its generation number can be made again: a taker
//! whose judgment predates that (it found a stale claim, then slept) may create a generation
//! above a fresh claim made since. So after its create a taker backs off when any claim below
//! its own is live, as it does when one above exists: of two claims made at once, the later
//! create's listing sees the earlier one. Only the winner logs the take-over (its run
//! resumes); a taker that loses logs that it backs off.
//!
//! On NFS (v3 and later) the exclusive create is decided by the server, so the race above
//! holds there too. A client's cached directory listing may be behind: after its create a
//! taker lists again (its own create invalidated the cache) and backs off if a higher
//! generation exists. Cached attributes may show an mtime up to a minute old (`acregmax`):
//! keep `stale` well above that (`--claim-stale-s` defaults to 120 s). A task that was paused
//! for longer than `stale` may find its claim superseded: its heartbeat sees that and
//! [`Claim::release`] reports it.

use std::fs::{File, OpenOptions};
use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};

pub struct Claim {
    path: PathBuf,
    token: String,
    /// Dropped to stop the heartbeat.
    stop: Option<mpsc::Sender<()>>,
    lost: Arc<AtomicBool>,
    beat: Option<JoinHandle<()>>,
}

/// The longest claim file read (a holder line is far shorter): a foreign file in the
/// claim's place is not read whole.
const MAX_CLAIM_BYTES: u64 = 4096;

/// Who holds a claim: host, process and a token no other claim has.
fn holder() -> String {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let host = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or_default();
    format!(
        "{} pid {} token {nanos:x}-{}\n",
        host.trim(),
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed)
    )
}

/// The folder and the file-name prefix of `run`'s claims.
fn prefix(run: &Path) -> (PathBuf, String) {
    let dir = match run.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = run
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    (dir, format!("{name}.claim."))
}

/// The claim files of `run`, lowest generation first.
pub fn claim_files(run: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let (dir, pre) = prefix(run);
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(e).with_context(|| format!("cannot list {}", dir.display())),
    };
    let mut found = vec![];
    for e in entries {
        let e = e.with_context(|| format!("cannot list {}", dir.display()))?;
        let name = e.file_name();
        let Some(generation) = name
            .to_str()
            .and_then(|n| n.strip_prefix(pre.as_str()))
            .and_then(parse_generation)
        else {
            continue;
        };
        found.push((generation, e.path()));
    }
    found.sort();
    Ok(found)
}

/// A generation as its file name writes it: decimal digits only (no sign, no spaces).
pub fn parse_generation(s: &str) -> Option<u64> {
    if s.is_empty() || s.len() > 20 || !s.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

/// A claim file's holder line and how long ago it was refreshed (None: it is gone).
fn read_claim(path: &Path) -> Result<Option<(String, Duration)>> {
    let mut f = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let modified = f
        .metadata()
        .and_then(|m| m.modified())
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut text = String::new();
    (&mut f)
        .take(MAX_CLAIM_BYTES)
        .read_to_string(&mut text)
        .ok();
    let age = SystemTime::now()
        .duration_since(modified)
        .unwrap_or_default();
    Ok(Some((text, age)))
}

/// Creates generation `g` of `run`'s claim for `token`; false when another task has it.
fn create(run: &Path, g: u64, token: &str) -> Result<Option<PathBuf>> {
    let (dir, pre) = prefix(run);
    let path = dir.join(format!("{pre}{g}"));
    match OpenOptions::new().write(true).create_new(true).open(&path) {
        Ok(mut f) => {
            f.write_all(token.as_bytes())
                .and_then(|_| f.sync_all())
                .with_context(|| format!("cannot write {}", path.display()))?;
            Ok(Some(path))
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(None),
        Err(e) => Err(e).with_context(|| format!("cannot create {}", path.display())),
    }
}

/// Removes `path` if it still holds `token` (false if it holds another's, or is gone).
fn remove_own(path: &Path, token: &str) -> bool {
    match read_claim(path) {
        Ok(Some((text, _))) if text == token => std::fs::remove_file(path).is_ok(),
        _ => false,
    }
}

impl Claim {
    /// Claims `run`, waiting (polling every `poll`) while another live task holds it and
    /// taking over a claim whose heartbeat is older than `stale`.
    pub fn acquire(run: &Path, stale: Duration, poll: Duration) -> Result<Claim> {
        let (dir, _) = prefix(run);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let token = holder();
        let mut waited = false;
        loop {
            let files = claim_files(run)?;
            // The stale claim this try means to take over: logged only once the try has won,
            // so of several takers only the one that holds the run says it resumes.
            let mut taking: Option<(PathBuf, String, Duration)> = None;
            let next = match files.last() {
                None => 1,
                Some((g, path)) => match read_claim(path)? {
                    // Released between the listing and the read: look again.
                    None => continue,
                    Some((by, age)) if age > stale => {
                        let next = g.checked_add(1).with_context(|| {
                            format!("{} has no generation after it", path.display())
                        })?;
                        taking = Some((path.clone(), by, age));
                        next
                    }
                    Some((by, _)) => {
                        if !waited {
                            tracing::info!(
                                "{} is claimed by {}; waiting",
                                run.display(),
                                by.trim()
                            );
                            waited = true;
                        }
                        std::thread::sleep(poll);
                        continue;
                    }
                },
            };
            let Some(path) = create(run, next, &token)? else {
                if let Some((stale_path, _, _)) = &taking {
                    tracing::info!(
                        "backing off from {}: another task took it over first",
                        stale_path.display()
                    );
                }
                continue;
            };
            let after = claim_files(run)?;
            let below: Vec<&PathBuf> = after
                .iter()
                .filter(|&&(g, _)| g < next)
                .map(|(_, p)| p)
                .collect();
            // A take-over acts on a judgment made before its create: meanwhile the stale claim
            // may have been taken over, released and its generations removed, and a fresh
            // claim made at a lower generation (this one's number reused). A live claim below
            // means that judgment is out of date; it stands, and this task backs off.
            let live_below = below
                .iter()
                .any(|p| matches!(read_claim(p), Ok(Some((_, age))) if age <= stale));
            if live_below || after.iter().any(|&(g, _)| g > next) {
                // Or a listing that was behind: a later generation is in force.
                remove_own(&path, &token);
                if let Some((stale_path, _, _)) = &taking {
                    tracing::info!(
                        "backing off from {}: a newer claim on {} is in force",
                        stale_path.display(),
                        run.display()
                    );
                }
                continue;
            }
            // The stale claim is taken over only if its file still holds the holder it was
            // judged by: gone, or made again under that generation by another task, means
            // another took it over (and released the run) first, and this one claims a free
            // run. Only one task removes that holder's file, so only one says it took over.
            if let Some((stale_path, by, age)) = &taking {
                if remove_own(stale_path, by) {
                    tracing::warn!(
                        "taking over {} (held by {}, silent for {:.0} s): its run resumes",
                        stale_path.display(),
                        by.trim(),
                        age.as_secs_f64()
                    );
                }
            }
            for lower in below {
                // Superseded: stale.
                let _ = std::fs::remove_file(lower);
            }
            return Ok(Claim::hold(run, path, token, stale));
        }
    }

    fn hold(run: &Path, path: PathBuf, token: String, stale: Duration) -> Claim {
        let (stop, wake) = mpsc::channel::<()>();
        let lost = Arc::new(AtomicBool::new(false));
        let gone = lost.clone();
        let (file, run, mine) = (path.clone(), run.to_path_buf(), token.clone());
        let every = (stale / 4).max(Duration::from_millis(50));
        let beat = std::thread::spawn(move || {
            // Woken at once when the claim is released (the sender dropped).
            while let Err(mpsc::RecvTimeoutError::Timeout) = wake.recv_timeout(every) {
                let superseded = claim_files(&run)
                    .map(|f| f.last().is_some_and(|(_, p)| *p != file))
                    .unwrap_or(false);
                let ours = matches!(read_claim(&file), Ok(Some((t, _))) if t == mine);
                if superseded || !ours {
                    tracing::error!(
                        "the claim {} was taken over: this task was silent for longer than the claim's stale time",
                        file.display()
                    );
                    gone.store(true, Ordering::Relaxed);
                    return;
                }
                if let Err(e) = File::options()
                    .write(true)
                    .open(&file)
                    .and_then(|f| f.set_modified(SystemTime::now()))
                {
                    tracing::warn!("cannot refresh the claim {}: {e}", file.display());
                }
            }
        });
        Claim {
            path,
            token,
            stop: Some(stop),
            lost,
            beat: Some(beat),
        }
    }

    /// The claim's file (its generation is the last part of the name).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether another task took the claim over while this one held it.
    pub fn lost(&self) -> bool {
        self.lost.load(Ordering::Relaxed)
    }

    /// Releases the claim; an error if it was taken over meanwhile, or its file no longer
    /// holds this task's token (then it is left alone: it is another's).
    pub fn release(mut self) -> Result<()> {
        self.stop_beat();
        let lost = self.lost();
        let removed = remove_own(&self.path, &self.token);
        self.path = PathBuf::new();
        if lost || !removed {
            bail!("this task's claim was taken over by another task while it ran");
        }
        Ok(())
    }

    fn stop_beat(&mut self) {
        self.stop.take();
        if let Some(b) = self.beat.take() {
            b.join().ok();
        }
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        self.stop_beat();
        if !self.path.as_os_str().is_empty() {
            remove_own(&self.path, &self.token);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Leaves a claim as a killed task does: its file, not refreshed since `ago`.
    fn leave_stale(run: &Path, generation: u64, ago: Duration) {
        let (dir, pre) = prefix(run);
        let p = dir.join(format!("{pre}{generation}"));
        std::fs::write(&p, "gone pid 1 token dead\n").unwrap();
        File::options()
            .write(true)
            .open(&p)
            .unwrap()
            .set_modified(SystemTime::now() - ago)
            .unwrap();
    }

    #[test]
    fn a_live_claim_makes_the_next_wait_and_a_stale_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("meta");
        let stale = Duration::from_secs(5);
        let poll = Duration::from_millis(20);
        let first = Claim::acquire(&run, stale, poll).unwrap();
        assert_eq!(claim_files(&run).unwrap().len(), 1);
        let released = Arc::new(AtomicBool::new(false));
        let waiter = {
            let (run, released) = (run.clone(), released.clone());
            std::thread::spawn(move || {
                Claim::acquire(&run, stale, poll).map(|_| released.load(Ordering::SeqCst))
            })
        };
        std::thread::sleep(Duration::from_millis(300));
        released.store(true, Ordering::SeqCst);
        first.release().unwrap();
        assert!(
            waiter.join().unwrap().unwrap(),
            "did not wait for the release"
        );
        assert!(claim_files(&run).unwrap().is_empty(), "released on drop");

        // A claim file nobody refreshes (its task was killed) is taken over: the next
        // generation, the stale one removed.
        leave_stale(&run, 7, Duration::from_secs(60));
        let taken = Claim::acquire(&run, stale, poll).unwrap();
        let files = claim_files(&run).unwrap();
        assert_eq!(files.len(), 1);
        assert_eq!(files[0].0, 8);
        assert!(std::fs::read_to_string(taken.path())
            .unwrap()
            .contains(&std::process::id().to_string()));
        taken.release().unwrap();
    }

    #[test]
    fn a_held_claim_keeps_its_heartbeat() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("e2e");
        let stale = Duration::from_secs(2);
        let c = Claim::acquire(&run, stale, Duration::from_millis(20)).unwrap();
        // Several heartbeats (every stale / 4); then the file must be younger than `stale`,
        // which leaves a loaded machine 1.5 s to run the heartbeat's thread.
        std::thread::sleep(Duration::from_millis(2500));
        let (_, age) = read_claim(c.path()).unwrap().unwrap();
        assert!(age < stale, "heartbeat {age:?} old");
        assert!(!c.lost());
        c.release().unwrap();
    }

    #[test]
    fn a_superseded_holder_notices_and_leaves_the_new_claim_alone() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("last2");
        let c =
            Claim::acquire(&run, Duration::from_millis(200), Duration::from_millis(10)).unwrap();
        // Another task took over (as if this one had been paused past the stale time).
        let newer = dir.path().join("last2.claim.2");
        std::fs::write(&newer, "other pid 2 token x\n").unwrap();
        let t0 = std::time::Instant::now();
        while !c.lost() {
            assert!(t0.elapsed() < Duration::from_secs(10), "never noticed");
            std::thread::sleep(Duration::from_millis(20));
        }
        std::fs::remove_file(c.path()).unwrap(); // the taker's clean-up
        assert!(c.release().is_err());
        assert_eq!(
            std::fs::read_to_string(&newer).unwrap(),
            "other pid 2 token x\n"
        );
    }

    #[test]
    fn foreign_files_beside_the_claims_are_not_generations() {
        for bad in ["", "+1", "-1", " 1", "1 ", "1a", "99999999999999999999999"] {
            assert_eq!(parse_generation(bad), None, "{bad:?}");
        }
        assert_eq!(parse_generation("0012"), Some(12));
    }
}
