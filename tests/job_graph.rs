//! The experiment as a job graph: tasks run stage by stage give the one-process table, two
//! tasks on one run train it once, and a killed task's run is taken over and resumed.

use std::path::Path;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};

use crate::common::{state, wait_for_step};
use navrl::config::Config;
use navrl::env::ActionVariant;
use navrl::pipeline::experiment::{experiment, parse_rows, report_folder};
use navrl::pipeline::job_graph::{run_task, tasks, Stage, STAGES};
use navrl::store::claim_files;

const SMALL: [&str; 6] = [
    "meta.steps=60",
    "meta.switch_every=40",
    "finetune.steps=40",
    "finetune.e2e_steps=40",
    "eval.starts=3",
    "camera.renderer=cpu",
];

fn small() -> (Config, Vec<(String, ActionVariant)>) {
    let o: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
    (
        Config::load("tiny", &o).unwrap(),
        parse_rows("condo:rotated").unwrap(),
    )
}

/// The episode numbers of an `episodes.jsonl`, in file order.
fn episode_numbers(episodes: &str) -> Vec<u64> {
    episodes
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["episode"]
                .as_u64()
                .unwrap()
        })
        .collect()
}

const STALE: Duration = Duration::from_secs(60);

#[test]
fn tasks_stage_by_stage_give_the_one_process_table() {
    let (cfg, rows) = small();
    let seeds = [1, 2];
    let graph = tempfile::tempdir().unwrap();
    // A stage that runs before what it waits for says so and trains nothing.
    let early = run_task(&cfg, graph.path(), &rows, &seeds, "lastk:0", STALE).unwrap_err();
    assert!(format!("{early:#}").contains("not finished"), "{early:#}");
    let mut table = String::new();
    for stage in STAGES {
        for i in 0..tasks(stage, seeds.len(), rows.len()).len() {
            if (stage, i) == (Stage::E2e, 1) {
                assert_a_partial_report(graph.path());
            }
            table = run_task(
                &cfg,
                graph.path(),
                &rows,
                &seeds,
                &format!("{}:{i}", stage.name()),
                STALE,
            )
            .unwrap();
        }
    }
    let one = tempfile::tempdir().unwrap();
    assert_eq!(
        table,
        experiment(&cfg, one.path(), &rows, &seeds, false).unwrap()
    );
    assert!(
        claim_files(&graph.path().join("seed-1/meta"))
            .unwrap()
            .is_empty(),
        "claims are released"
    );
    let merged = report_folder(graph.path(), None).unwrap();
    assert!(merged.starts_with(&table), "{merged}");
    assert!(
        merged.contains("10 of 10 cells x seeds finished"),
        "{merged}"
    );
}

/// Both metas and seed 1's e2e finished: `navrl report` merges them and says what is missing.
fn assert_a_partial_report(dir: &Path) {
    let md = report_folder(dir, None).unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| condo | rotated |"))
        .unwrap_or_else(|| panic!("{md}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    // | condo | rotated | e2e | last4 | last3 | last2 | meta |
    assert!(cells[3].ends_with("(1/2 seeds)"), "{row}");
    assert_eq!(&cells[4..7], ["-", "-", "-"], "{row}");
    assert!(
        !cells[7].contains("seeds") && cells[7].contains('['),
        "{row}"
    );
    assert!(md.contains("Partial: 3 of 10 cells x seeds"), "{md}");
    assert!(md.contains("3 of 10 cells x seeds finished"), "{md}");
    let csv = std::fs::read_to_string(dir.join("msf.csv")).unwrap();
    assert!(csv.lines().next().unwrap().contains("e2e_seeds"), "{csv}");
}

#[test]
fn two_tasks_on_one_run_train_it_once() {
    let (cfg, rows) = small();
    let dir = tempfile::tempdir().unwrap();
    let both: Vec<String> = std::thread::scope(|s| {
        let go = || s.spawn(|| run_task(&cfg, dir.path(), &rows, &[], "meta:0", STALE).unwrap());
        let (a, b) = (go(), go());
        vec![a.join().unwrap(), b.join().unwrap()]
    });
    assert!(
        both.iter().all(|m| m.contains("finished at step 60")),
        "{both:?}"
    );
    // One run's episodes: a second trainer would have appended its own after the first's.
    let read = |d: &Path| std::fs::read_to_string(d.join("meta/episodes.jsonl")).unwrap();
    let episodes = read(dir.path());
    let numbers = episode_numbers(&episodes);
    assert!(
        numbers.windows(2).all(|w| w[0] < w[1]),
        "episodes logged twice: {numbers:?}"
    );
    let solo = tempfile::tempdir().unwrap();
    run_task(&cfg, solo.path(), &rows, &[], "meta:0", STALE).unwrap();
    assert_eq!(
        episodes,
        read(solo.path()),
        "the same run as one task alone"
    );
}

/// What a tracing subscriber writes, line by line, each with the moment it was written.
#[derive(Clone, Default)]
struct Logged(Arc<Mutex<Vec<(SystemTime, String)>>>);

/// One event's text, kept when the subscriber is done writing it.
struct Event(Logged, Vec<u8>);

impl std::io::Write for Event {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.1.extend_from_slice(b);
        Ok(b.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for Event {
    fn drop(&mut self) {
        let text = String::from_utf8_lossy(&self.1).into_owned();
        if let Ok(mut lines) = (self.0).0.lock() {
            lines.push((SystemTime::now(), text));
        }
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Logged {
    type Writer = Event;

    fn make_writer(&'a self) -> Event {
        Event(self.clone(), vec![])
    }
}

impl Logged {
    /// The first line containing `needle`, and when it was written.
    fn find(&self, needle: &str) -> Option<(SystemTime, String)> {
        let lines = self.0.lock().unwrap();
        lines.iter().find(|(_, l)| l.contains(needle)).cloned()
    }
}

/// The killed task's claim goes stale after this; its heartbeat beats every quarter of it, so
/// the next task finds the claim live and must wait. Long enough that a loaded machine's next
/// task reaches its claim before the killed one's goes stale.
const CLAIM_STALE: Duration = Duration::from_secs(6);

#[test]
fn a_killed_task_is_taken_over_and_its_run_resumed() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("meta");
    let mut child = Command::new(env!("CARGO_BIN_EXE_navrl"))
        .args([
            "experiment",
            "-c",
            "tiny",
            "--rows",
            "condo:rotated",
            "--task",
            "meta:0",
            "--claim-stale-s",
            &CLAIM_STALE.as_secs().to_string(),
        ])
        .args([
            "--set",
            "meta.steps=100000",
            "--set",
            "meta.checkpoint_every=50",
        ])
        .args(["--set", "camera.renderer=cpu", "--out"])
        .arg(dir.path())
        .spawn()
        .unwrap();
    wait_for_step(&run, 50);
    child.kill().unwrap(); // SIGKILL: no clean-up, the claim stays behind
    child.wait().unwrap();
    let left = claim_files(&run).unwrap();
    assert_eq!(left.len(), 1, "a killed task leaves its claim");
    // Its last heartbeat: nothing refreshes the claim after the kill.
    let beat = std::fs::metadata(&left[0].1)
        .and_then(|m| m.modified())
        .unwrap();
    let at_kill = state(&run).unwrap()["step"].as_u64().unwrap();

    // The next task waits for the claim to go stale, takes it over and resumes the run.
    let mut o: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
    o.push(format!("meta.steps={}", at_kill + 40));
    let cfg = Config::load("tiny", &o).unwrap();
    let rows = parse_rows("condo:rotated").unwrap();
    let log = Logged::default();
    let subscriber = tracing_subscriber::fmt()
        .with_writer(log.clone())
        .with_ansi(false)
        .with_max_level(tracing::Level::INFO)
        .finish();
    let done = tracing::subscriber::with_default(subscriber, || {
        run_task(&cfg, dir.path(), &rows, &[], "meta:0", CLAIM_STALE)
    })
    .unwrap();
    // The wait alone: from the killed task's last heartbeat to the take-over, which the
    // taker logs once it has won the claim.
    assert!(
        log.find("is claimed by").is_some(),
        "the next task found the claim stale already: it never waited"
    );
    let (took_over, line) = log
        .find("taking over")
        .expect("the next task logs its take-over");
    let silent = took_over.duration_since(beat).unwrap_or_default();
    eprintln!("took the claim over {silent:?} after its last heartbeat: {line}");
    assert!(
        silent >= CLAIM_STALE,
        "took over a claim {silent:?} after its last heartbeat, before it was stale ({CLAIM_STALE:?})"
    );
    assert!(
        done.contains(&format!("finished at step {}", at_kill + 40)),
        "{done}"
    );
    let s = state(&run).unwrap();
    assert_eq!(s["finished"], true);
    assert!(claim_files(&run).unwrap().is_empty());
    let episodes = std::fs::read_to_string(run.join("episodes.jsonl")).unwrap();
    // Resumed, not restarted: the episode count runs on from the killed task's.
    let numbers = episode_numbers(&episodes);
    assert!(numbers.windows(2).all(|w| w[1] == w[0] + 1), "{numbers:?}");
    let first: serde_json::Value = serde_json::from_str(episodes.lines().next().unwrap()).unwrap();
    assert!(
        first["step"].as_u64().unwrap() <= at_kill,
        "the run's earlier lines are kept"
    );
}
