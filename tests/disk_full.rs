//! A full disk mid-run: `navrl train-meta` on a small tmpfs that fills up after its first
//! checkpoints stops with an error that says so, keeps the last good weights and state, and
//! `--resume` after space is freed continues to the end. Mounting a tmpfs needs root (CI runs
//! as root); elsewhere the test says it is skipped.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use navrl::config::Config;
use navrl::store::{load_model, RunDir};

use crate::common::{state, wait_for_step};

const BIN: &str = env!("CARGO_BIN_EXE_navrl");

/// A tmpfs mounted for the test's life.
struct Tmpfs {
    at: PathBuf,
    _dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(size: &str) -> Option<Tmpfs> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            crate::common::skip("mounting a tmpfs needs root");
            return None;
        }
        let dir = tempfile::tempdir().ok()?;
        let at = dir.path().to_path_buf();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&at)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            crate::common::skip("this machine refuses to mount a tmpfs");
            return None;
        }
        Some(Tmpfs { at, _dir: dir })
    }

    /// Bytes still free.
    fn free(&self) -> u64 {
        let c = std::ffi::CString::new(self.at.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid C string and a zeroed statvfs the call fills in.
        let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::statvfs(c.as_ptr(), &mut s) }, 0);
        s.f_bavail * s.f_frsize
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.at).status();
    }
}

/// A child killed if the test fails before it ends.
struct Killed(Option<std::process::Child>);

impl Killed {
    fn wait_with_output(mut self) -> std::process::Output {
        self.0.take().unwrap().wait_with_output().unwrap()
    }
}

impl Drop for Killed {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn train(out: &Path, steps: u64) -> Command {
    let mut c = Command::new(BIN);
    c.args(["train-meta", "-c", "tiny", "--resume", "--out"])
        .arg(out)
        .args(["--set", &format!("meta.steps={steps}")])
        .args(["--set", "meta.checkpoint_every=20"])
        .args(["--set", "camera.renderer=cpu"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

#[test]
fn a_full_disk_stops_the_run_cleanly_and_resume_continues() {
    let Some(fs) = Tmpfs::mount("64m") else {
        return;
    };
    let run = fs.at.join("meta");
    let child = Killed(Some(train(&run, 100_000).spawn().unwrap()));
    wait_for_step(&run, 40);
    let weights_bytes = std::fs::metadata(run.join("weights.safetensors"))
        .unwrap()
        .len();
    // Fill the disk but for a few KB: the metrics' lines still fit, the next checkpoint not.
    let filler = fs.at.join("filler");
    let leave = 8 << 10;
    assert!(weights_bytes > leave * 3, "{weights_bytes}");
    std::fs::write(&filler, vec![0u8; (fs.free() - leave) as usize]).unwrap();
    let t0 = Instant::now();
    let out = child.wait_with_output();
    assert!(t0.elapsed() < Duration::from_secs(120));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(
        err.contains(&run.display().to_string()),
        "names the file: {err}"
    );

    // The last good checkpoint: a state and the weights it names, both whole.
    let dir = RunDir { path: run.clone() };
    let st = dir.state().unwrap();
    assert!(!st.finished && st.step >= 40, "{st:?}");
    let cfg = Config::from_toml(
        &std::fs::read_to_string(run.join("config.toml")).unwrap(),
        &[],
    )
    .unwrap();
    let (_, h) = load_model(&cfg, &run.join("weights.safetensors")).unwrap();
    assert!(
        h.step >= st.step,
        "weights of step {} for a state of {}",
        h.step,
        st.step
    );

    std::fs::remove_file(&filler).unwrap();
    let out = train(&run, st.step + 40).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = state(&run).unwrap();
    assert_eq!(s["finished"], true);
    assert_eq!(s["step"].as_u64(), Some(st.step + 40));
    assert!(
        std::fs::read_dir(&run).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".part")),
        "a failed save's scratch file was left"
    );
}
