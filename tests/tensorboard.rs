//! TensorBoard event files of training runs, read back with navrl's own reader (the Python
//! check in `tests/python.sh` reads them with TensorBoard's): every tag there, the episodes'
//! values those of `episodes.jsonl`, and the step axis never running back across a kill and
//! `--resume`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use navrl::tfevents::{event_files, read_values, Read};

use crate::common::{run_ok, state, wait_for_step};

const BIN: &str = env!("CARGO_BIN_EXE_navrl");

fn train_meta(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(["train-meta", "-c", "tiny", "--out"]).arg(out);
    for o in [
        "camera.renderer=cpu",
        "log.image_every=5",
        "meta.checkpoint_every=50",
    ]
    .iter()
    .chain(extra)
    {
        c.args(["--set", o]);
    }
    c.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

fn event_file(run: &Path) -> PathBuf {
    let files = event_files(run).unwrap();
    assert_eq!(files.len(), 1, "one event file per run: {files:?}");
    files[0].clone()
}

fn values(run: &Path) -> Vec<Read> {
    read_values(&std::fs::read(event_file(run)).unwrap())
}

fn returns_jsonl(run: &Path) -> Vec<f32> {
    std::fs::read_to_string(run.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["return"]
                .as_f64()
                .unwrap() as f32
        })
        .collect()
}

fn of<'a>(v: &'a [Read], tag: &str) -> Vec<&'a Read> {
    v.iter().filter(|r| r.tag == tag).collect()
}

/// Each tag's steps never go back in file order, and the episodes are the JSON lines'.
fn assert_consistent(run: &Path, v: &[Read]) {
    let mut tags: Vec<&str> = v.iter().map(|r| r.tag.as_str()).collect();
    tags.sort();
    tags.dedup();
    for t in tags {
        let steps: Vec<u64> = of(v, t).iter().map(|r| r.step).collect();
        assert!(steps.windows(2).all(|w| w[0] <= w[1]), "{t}: {steps:?}");
    }
    let tb: Vec<f32> = of(v, "episode/return")
        .iter()
        .map(|r| r.scalar.unwrap())
        .collect();
    assert_eq!(tb, returns_jsonl(run));
}

#[test]
fn a_training_run_writes_every_tag_and_a_resumed_one_never_runs_back() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("meta");
    run_ok(&mut train_meta(&run, &["meta.steps=400"]));
    let v = values(&run);
    for tag in [
        "episode/return",
        "episode/return_ma",
        "episode/length",
        "episode/distance_m",
        "train/loss",
        "train/td_abs",
        "train/epsilon",
        "train/lr",
        "replay/fill",
        "perf/env_steps_per_s",
        "perf/train_steps_per_s",
        "crashes/too_close",
        "crashes/contact",
        "camera/q_values",
    ] {
        assert!(!of(&v, tag).is_empty(), "no {tag}");
    }
    assert!(v.iter().any(|r| r.tag.starts_with("return/")));
    assert!(of(&v, "camera/q_values").iter().all(|r| r.scalar.is_none()));
    assert_consistent(&run, &v);

    // Killed between checkpoints, resumed: the events past the checkpoint are dropped and
    // written again, as the JSON lines are.
    let run = tmp.path().join("killed");
    let mut child = train_meta(&run, &["meta.steps=100000"]).spawn().unwrap();
    wait_for_step(&run, 150);
    std::thread::sleep(std::time::Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    let at = state(&run).unwrap()["step"].as_u64().unwrap();
    let budget = format!("meta.steps={}", at + 400);
    run_ok(train_meta(&run, &[budget.as_str()]).arg("--resume"));
    let after = values(&run);
    assert_consistent(&run, &after);
    assert!(of(&after, "train/loss").iter().any(|r| r.step > at + 200));
}
