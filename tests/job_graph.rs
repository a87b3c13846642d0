//! The experiment as a job graph: tasks run stage by stage give the one-process table, two
//! tasks on one run train it once, and a killed task's run is taken over and resumed.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::{state, wait_for_step};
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
    assert_eq!(
        claim_files(&run).unwrap().len(),
        1,
        "a killed task leaves its claim"
    );
    let at_kill = state(&run).unwrap()["step"].as_u64().unwrap();

    // The next task waits for the claim to go stale, takes it over and resumes the run.
    let mut o: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
    o.push(format!("meta.steps={}", at_kill + 40));
    let cfg = Config::load("tiny", &o).unwrap();
    let rows = parse_rows("condo:rotated").unwrap();
    let t = Instant::now();
    let done = run_task(
        &cfg,
        dir.path(),
        &rows,
        &[],
        "meta:0",
        Duration::from_secs(2),
    )
    .unwrap();
    assert!(
        t.elapsed() >= Duration::from_secs(1),
        "took over a claim before it was stale"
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
