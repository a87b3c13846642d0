//! Claims under races: 8 processes find the same stale claim at once, 200 rounds. In every
//! round exactly one holds the run at a time, nobody removes a claim it does not hold, and
//! exactly one says it takes the stale claim over: the one that held the run first. The
//! processes are this test binary run again in child mode (`NAVRL_CLAIM_RACE`), each logging
//! to its stderr.

use std::fs::OpenOptions;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

use navrl::store::{claim_files, Claim};

const PROCESSES: usize = 8;
const ROUNDS: usize = 200;
const CHILD: &str = "NAVRL_CLAIM_RACE";

fn run_of(dir: &Path, round: usize) -> PathBuf {
    dir.join(format!("run-{round}"))
}

/// Waits until all processes have reached `round` (a file each in the round's folder).
fn barrier(dir: &Path, round: usize, me: usize) {
    let at = dir.join(format!("barrier-{round}"));
    std::fs::create_dir_all(&at).unwrap();
    std::fs::write(at.join(me.to_string()), "").unwrap();
    let t0 = Instant::now();
    while std::fs::read_dir(&at).unwrap().count() < PROCESSES {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "round {round}: barrier"
        );
        std::thread::sleep(Duration::from_micros(500));
    }
}

fn violation(dir: &Path, what: String) {
    let mut f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("violations"))
        .unwrap();
    writeln!(f, "{what}").unwrap();
}

/// One racing process: every round, claim the round's run, hold it briefly, release it.
fn child(dir: &Path, me: usize) {
    for round in 0..ROUNDS {
        barrier(dir, round, me);
        let run = run_of(dir, round);
        let claim =
            Claim::acquire(&run, Duration::from_secs(30), Duration::from_millis(2)).unwrap();
        // Inside: nobody else may be.
        let inside = dir.join(format!("inside-{round}"));
        match OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&inside)
        {
            Ok(_) => {
                std::thread::sleep(Duration::from_millis(1));
                std::fs::remove_file(&inside).unwrap();
            }
            Err(e) => violation(dir, format!("round {round}: {me} held with another: {e}")),
        }
        let mut log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(dir.join(format!("held-{round}")))
            .unwrap();
        writeln!(log, "{me}").unwrap();
        if let Err(e) = claim.release() {
            violation(dir, format!("round {round}: {me}: {e:#}"));
        }
    }
}

#[test]
#[ignore = "a racing process that eight_processes_race_for_one_stale_claim_and_exactly_one_holds starts"]
fn child_mode() {
    let (Ok(dir), Ok(me)) = (std::env::var(CHILD), std::env::var("NAVRL_CLAIM_ME")) else {
        crate::common::skip("started by hand, not as a racing process: no race to run");
        return;
    };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_max_level(tracing::Level::INFO)
        .init();
    child(Path::new(&dir), me.parse().unwrap());
}

/// The lines of a racing process's log that say it takes round `round`'s stale claim over.
fn take_overs(log: &str, round: usize) -> usize {
    // The stale claim's path, then its holder.
    let claim = format!("run-{round}.claim.1 (held by");
    log.lines()
        .filter(|l| l.contains("taking over") && l.contains(&claim))
        .count()
}

#[test]
fn eight_processes_race_for_one_stale_claim_and_exactly_one_holds() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    for round in 0..ROUNDS {
        // What a killed task leaves: a claim nobody has refreshed for an hour.
        let p = dir.join(format!("run-{round}.claim.1"));
        std::fs::write(&p, "gone pid 1 token dead\n").unwrap();
        std::fs::File::options()
            .write(true)
            .open(&p)
            .unwrap()
            .set_modified(SystemTime::now() - Duration::from_secs(3600))
            .unwrap();
    }
    let exe = std::env::current_exe().unwrap();
    let children: Vec<_> = (0..PROCESSES)
        .map(|me| {
            Command::new(&exe)
                .args([
                    "--exact",
                    &crate::common::test_name(module_path!(), "child_mode"),
                ])
                .args(["--ignored", "--test-threads", "1"])
                .env(CHILD, dir)
                .env("NAVRL_CLAIM_ME", me.to_string())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut logs = vec![];
    for c in children {
        let (_, stderr) = crate::common::succeeded(c.wait_with_output().unwrap());
        logs.push(stderr);
    }
    let violations = std::fs::read_to_string(dir.join("violations")).unwrap_or_default();
    assert!(violations.is_empty(), "{violations}");
    for round in 0..ROUNDS {
        let held = std::fs::read_to_string(dir.join(format!("held-{round}"))).unwrap();
        let mut who: Vec<usize> = held.lines().map(|l| l.parse().unwrap()).collect();
        let first: usize = held.lines().next().unwrap().parse().unwrap();
        who.sort();
        assert_eq!(who, (0..PROCESSES).collect::<Vec<_>>(), "round {round}");
        // The others held the run after the first released it: a free run, nothing to take
        // over. A loser of the race that said it takes over would be a second line.
        let said: Vec<usize> = logs.iter().map(|l| take_overs(l, round)).collect();
        let mut expected = vec![0; PROCESSES];
        expected[first] = 1;
        assert_eq!(
            said, expected,
            "round {round}: take-overs logged per process; process {first} held the run first"
        );
        assert!(
            claim_files(&run_of(dir, round)).unwrap().is_empty(),
            "round {round}: a claim left behind"
        );
    }
}
