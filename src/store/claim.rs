//! A claim on a run directory, so tasks on machines that share a filesystem never train the
//! same run at once: a file `<run>.claim` made with `create_new` (atomic on local filesystems
//! and NFS v3+) naming its holder. Its modification time is a heartbeat a thread refreshes
//! while the claim is held; a claim not refreshed for `stale` belonged to a killed task and
//! is taken over, and the run it left is resumed.

use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use anyhow::{Context, Result};

pub struct Claim {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    beat: Option<JoinHandle<()>>,
}

/// Who holds a claim: host and process, as the file says it.
fn holder() -> String {
    let host = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
    format!("{} pid {}\n", host.trim(), std::process::id())
}

fn claim_path(run: &Path) -> PathBuf {
    let mut p = run.as_os_str().to_owned();
    p.push(".claim");
    PathBuf::from(p)
}

impl Claim {
    /// Claims `run`, waiting (polling every `poll`) while another live task holds it and
    /// taking over a claim whose heartbeat is older than `stale`.
    pub fn acquire(run: &Path, stale: Duration, poll: Duration) -> Result<Claim> {
        let path = claim_path(run);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let mut waited = false;
        loop {
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    f.write_all(holder().as_bytes())
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    return Ok(Claim::hold(path, stale));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => {
                    return Err(e).with_context(|| format!("cannot create {}", path.display()))
                }
            }
            let age = std::fs::metadata(&path)
                .and_then(|m| m.modified())
                .map(|t| SystemTime::now().duration_since(t).unwrap_or_default());
            match age {
                Ok(age) if age > stale => take_over(&path, age)?,
                // Released between the two calls: try again at once.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                _ => {
                    if !waited {
                        let by = std::fs::read_to_string(&path).unwrap_or_default();
                        tracing::info!("{} is claimed by {}; waiting", run.display(), by.trim());
                        waited = true;
                    }
                    std::thread::sleep(poll);
                }
            }
        }
    }

    fn hold(path: PathBuf, stale: Duration) -> Claim {
        let stop = Arc::new(AtomicBool::new(false));
        let (flag, file) = (stop.clone(), path.clone());
        let every = (stale / 4).max(Duration::from_millis(50));
        let beat = std::thread::spawn(move || {
            let tick = Duration::from_millis(50).min(every);
            let mut since = Duration::ZERO;
            while !flag.load(Ordering::Relaxed) {
                std::thread::sleep(tick);
                since += tick;
                if since >= every {
                    since = Duration::ZERO;
                    if let Err(e) = File::options()
                        .write(true)
                        .open(&file)
                        .and_then(|f| f.set_modified(SystemTime::now()))
                    {
                        tracing::warn!("cannot refresh the claim {}: {e}", file.display());
                    }
                }
            }
        });
        Claim {
            path,
            stop,
            beat: Some(beat),
        }
    }
}

/// Moves a stale claim aside (a rename: of two takers only one finds the file) and removes it.
fn take_over(path: &Path, age: Duration) -> Result<()> {
    let aside = path.with_extension(format!("claim.stale-{}", std::process::id()));
    match std::fs::rename(path, &aside) {
        Ok(()) => {
            let by = std::fs::read_to_string(&aside).unwrap_or_default();
            tracing::warn!(
                "taking over {} (held by {}, silent for {:.0} s): its run resumes",
                path.display(),
                by.trim(),
                age.as_secs_f64()
            );
            std::fs::remove_file(&aside).ok();
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("cannot take over {}", path.display())),
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(b) = self.beat.take() {
            b.join().ok();
        }
        std::fs::remove_file(&self.path).ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn a_live_claim_makes_the_next_wait_and_a_stale_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("meta");
        let stale = Duration::from_secs(5);
        let poll = Duration::from_millis(20);
        let first = Claim::acquire(&run, stale, poll).unwrap();
        assert!(claim_path(&run).exists());
        let t = Instant::now();
        let waiter = {
            let run = run.clone();
            std::thread::spawn(move || Claim::acquire(&run, stale, poll).map(|_| t.elapsed()))
        };
        std::thread::sleep(Duration::from_millis(300));
        drop(first);
        let waited = waiter.join().unwrap().unwrap();
        assert!(
            waited >= Duration::from_millis(300),
            "did not wait: {waited:?}"
        );
        assert!(!claim_path(&run).exists(), "released on drop");

        // A claim file nobody refreshes (its task was killed) is taken over once stale.
        std::fs::write(claim_path(&run), "gone pid 1\n").unwrap();
        let old = SystemTime::now() - Duration::from_secs(60);
        File::options()
            .write(true)
            .open(claim_path(&run))
            .unwrap()
            .set_modified(old)
            .unwrap();
        let t = Instant::now();
        let taken = Claim::acquire(&run, stale, poll).unwrap();
        assert!(t.elapsed() < Duration::from_secs(2));
        assert!(std::fs::read_to_string(claim_path(&run))
            .unwrap()
            .contains(&std::process::id().to_string()));
        drop(taken);
    }

    #[test]
    fn a_held_claim_keeps_its_heartbeat() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("e2e");
        let stale = Duration::from_millis(400);
        let c = Claim::acquire(&run, stale, Duration::from_millis(20)).unwrap();
        std::thread::sleep(Duration::from_millis(900));
        let age = SystemTime::now()
            .duration_since(
                std::fs::metadata(claim_path(&run))
                    .unwrap()
                    .modified()
                    .unwrap(),
            )
            .unwrap();
        assert!(age < stale, "heartbeat {age:?} old");
        drop(c);
    }
}
