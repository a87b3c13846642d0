//! Every write survives a kill: `navrl train-meta`, `finetune` and `experiment --task` are
//! SIGKILLed at least 50 times between them, each kill timed from what the run directory
//! shows (a checkpoint the killed process saved, a save of its under way), until enough kills
//! have landed after a checkpoint and in a save; after every kill each file of the run is
//! whole (the config, the state, every weights file, the metrics), and `--resume` goes on
//! from it; at the end a resumed run finishes. (A resumed run refills its replay from empty,
//! so it does not reach the weights an uninterrupted run reaches; the test holds it to a
//! valid, finished run.)

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use navrl::config::Config;
use navrl::store::{load_model, RunDir};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::common::{run_ok, state, PATIENCE};

const BIN: &str = env!("CARGO_BIN_EXE_navrl");

/// Tiny runs that save every 10 steps and would train far longer than the test lets them.
const LONG: [&str; 10] = [
    "meta.steps=1000000",
    "meta.switch_every=40",
    "meta.checkpoint_every=10",
    "finetune.steps=1000000",
    "finetune.checkpoint_every=10",
    "finetune.probe_every=30",
    "finetune.wait_before_train=5",
    "eval.starts=2",
    "camera.renderer=cpu",
    "rl.buffer=2000",
];

fn command(args: &[&str], out: &Path, extra: &[String]) -> Command {
    let mut c = Command::new(BIN);
    c.args(args).args(["-c", "tiny", "--out"]).arg(out);
    for o in LONG
        .iter()
        .map(|s| s.to_string())
        .chain(extra.iter().cloned())
    {
        c.args(["--set", &o]);
    }
    c.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// Every file a run directory holds is whole: each parses, each weights file loads. Returns
/// the names of the saves a kill cut short (their `.part` files, never read).
fn assert_whole(run: &Path) -> Vec<String> {
    let dir = RunDir {
        path: run.to_path_buf(),
    };
    let Ok(cfg_text) = std::fs::read_to_string(run.join("config.toml")) else {
        return vec![]; // killed before the run directory had anything in it
    };
    let cfg = Config::from_toml(&cfg_text, &[]).expect("config.toml is whole");
    let st = dir.state_if_any().expect("state.json is whole");
    dir.episodes().expect("episodes.jsonl is whole");
    dir.probes().expect("probes.jsonl is whole");
    dir.confirms().expect("confirm.jsonl is whole");
    let mut parts = vec![];
    for e in std::fs::read_dir(run).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".part") {
            parts.push(name);
        } else if name.ends_with(".safetensors") {
            let (_, h) =
                load_model(&cfg, &p).unwrap_or_else(|e| panic!("{} is torn: {e:#}", p.display()));
            if let (Some(s), "weights.safetensors") = (&st, name.as_str()) {
                assert!(h.step >= s.step, "the weights are older than the state");
            }
        }
    }
    parts
}

/// The saves under way in `run` by process `pid`: a save writes `<file>.<pid>-<n>.part` and
/// renames it over `<file>` once it is on disk.
fn saves_of(run: &Path, pid: u32) -> usize {
    let mark = format!(".{pid}-");
    std::fs::read_dir(run).map_or(0, |d| {
        d.flatten()
            .filter(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                name.ends_with(".part") && name.contains(&mark)
            })
            .count()
    })
}

/// The run holds a checkpoint: weights, and a state past step 0.
fn has_checkpoint(run: &Path) -> bool {
    run.join("weights.safetensors").exists() && step_of(run) > 0
}

/// The last lines of a killed run's log.
fn tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(30)..].join("\n")
}

/// Polls `run` every millisecond until `done` holds; fails if `child` ends first.
fn watch(child: &mut Child, log: &Path, what: &str, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("{what}: the run ended by itself ({status}):\n{}", tail(log));
        }
        assert!(
            t0.elapsed() < PATIENCE,
            "{what}: not within {PATIENCE:?}:\n{}",
            tail(log)
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Where kills landed.
#[derive(Debug, Default, Clone, Copy)]
struct Kills {
    all: usize,
    /// The killed process had saved a checkpoint of its own when the kill struck: the files
    /// checked after it had been written by it, not only begun.
    after_checkpoint: usize,
    /// The kill cut a save of the killed process short (its `.part` file was left).
    in_save: usize,
}

impl std::ops::AddAssign for Kills {
    fn add_assign(&mut self, o: Kills) {
        self.all += o.all;
        self.after_checkpoint += o.after_checkpoint;
        self.in_save += o.in_save;
    }
}

/// When a kill strikes, timed from what the run directory shows.
#[derive(Debug, Clone, Copy)]
enum Moment {
    /// Once this process has saved a checkpoint of its own, at its next save's `.part` file.
    InSave,
    /// At a random moment after this process saved a checkpoint of its own.
    AfterCheckpoint,
    /// At a random moment after the start: in its start-up or first steps, perhaps before
    /// any checkpoint.
    Early,
}

/// Runs `cmd` (with `--resume`) and SIGKILLs it again and again, checking the run after each
/// kill, until it has at least `want` (and `want.all` kills), or fails after `3 * want.all`.
/// The kills cycle through the [`Moment`]s.
fn kill_repeatedly(mut cmd: impl FnMut() -> Command, run: &Path, want: Kills, seed: u64) -> Kills {
    let logs = tempfile::tempdir().unwrap();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut got = Kills::default();
    let moments = [Moment::InSave, Moment::AfterCheckpoint, Moment::Early];
    while got.all < want.all
        || got.after_checkpoint < want.after_checkpoint
        || got.in_save < want.in_save
    {
        assert!(
            got.all < 3 * want.all,
            "{}: after {} kills only {got:?}, wanted {want:?}",
            run.display(),
            got.all
        );
        let k = got.all;
        let log = logs.path().join(format!("kill-{k}.log"));
        let mut c = cmd();
        c.arg("--resume")
            .stderr(std::fs::File::create(&log).unwrap());
        let from = step_of(run);
        let mut child = c.spawn().unwrap();
        let pid = child.id();
        let moment = moments[k % moments.len()];
        let what = format!("kill {k} ({moment:?})");
        match moment {
            Moment::InSave => {
                watch(&mut child, &log, &what, || step_of(run) > from);
                watch(&mut child, &log, &what, || saves_of(run, pid) > 0);
            }
            Moment::AfterCheckpoint => {
                watch(&mut child, &log, &what, || step_of(run) > from);
                std::thread::sleep(Duration::from_millis(rng.random_range(0..1000)));
            }
            Moment::Early => {
                std::thread::sleep(Duration::from_millis(rng.random_range(0..2500)));
            }
        }
        // This process's own checkpoint, not an earlier one's: a kill in start-up counts only
        // as a kill.
        let had_checkpoint = has_checkpoint(run) && step_of(run) > from;
        child.kill().unwrap(); // SIGKILL
        let status = child.wait().unwrap();
        assert!(
            !status.success(),
            "{what}: the run ended by itself:\n{}",
            tail(&log)
        );
        let cut = saves_of(run, pid) > 0;
        assert_whole(run);
        got += Kills {
            all: 1,
            after_checkpoint: usize::from(had_checkpoint),
            in_save: usize::from(cut),
        };
    }
    crate::common::say(&format!("{}: {got:?}", run.display()));
    got
}

/// Resumes the run once more with a budget a little past where it got, to its end.
fn finish(mut cmd: Command, run: &Path) {
    run_ok(cmd.arg("--resume"));
    let s = state(run).expect("a finished run has a state");
    assert_eq!(s["finished"], true, "{s}");
    let left = assert_whole(run);
    assert!(
        left.is_empty(),
        "a resumed run removes what a kill left half written: {left:?}"
    );
}

fn step_of(run: &Path) -> u64 {
    state(run).and_then(|s| s["step"].as_u64()).unwrap_or(0)
}

#[test]
fn fifty_kills_leave_whole_runs_that_resume() {
    let tmp = tempfile::tempdir().unwrap();
    // Of each run's kills, at least so many after a checkpoint and in a save: the kills keep
    // coming until they are there.
    let want = |all| Kills {
        all,
        after_checkpoint: all / 2,
        in_save: all / 5,
    };
    let meta: PathBuf = tmp.path().join("meta");
    let mut kills = kill_repeatedly(|| command(&["train-meta"], &meta, &[]), &meta, want(20), 1);
    let budget = format!("meta.steps={}", step_of(&meta) + 30);
    finish(command(&["train-meta"], &meta, &[budget]), &meta);

    let ft = tmp.path().join("condo-last2");
    let finetune = |extra: &[String]| {
        let mut c = command(&["finetune"], &ft, extra);
        c.args(["--env", "condo", "--train-type", "last2", "--meta"])
            .arg(&meta);
        c
    };
    kills += kill_repeatedly(|| finetune(&[]), &ft, want(20), 2);
    finish(
        finetune(&[format!("finetune.steps={}", step_of(&ft) + 30)]),
        &ft,
    );

    // A task of the experiment's job graph, under its claim: each kill leaves the claim
    // behind, and the next task takes it over once stale (the waits above start from the
    // task's own checkpoints, after that).
    let exp = tmp.path().join("exp");
    let task = |extra: &[String]| {
        let mut c = command(&["experiment"], &exp, extra);
        c.args([
            "--rows",
            "condo:normal",
            "--task",
            "meta:0",
            "--claim-stale-s",
            "1",
        ]);
        c
    };
    let run = exp.join("meta");
    kills += kill_repeatedly(|| task(&[]), &run, want(10), 3);
    let budget = format!("meta.steps={}", step_of(&run) + 30);
    finish(task(&[budget]), &run);
    eprintln!(
        "{} kills: {} after a checkpoint, {} in a save",
        kills.all, kills.after_checkpoint, kills.in_save
    );
}

/// A fine-tune killed after its first probe saved the run state and before its first
/// checkpoint (a window as long as `finetune.checkpoint_every`) resumes from its initial
/// weights and reaches the weights of a run never killed.
#[test]
fn a_run_killed_before_its_first_checkpoint_resumes_to_the_same_weights() {
    let tmp = tempfile::tempdir().unwrap();
    let meta = tmp.path().join("meta");
    run_ok(&mut command(
        &["train-meta"],
        &meta,
        &["meta.steps=30".into()],
    ));
    let finetune = |run: &Path, steps: u64| {
        let mut c = command(
            &["finetune"],
            run,
            &[
                format!("finetune.steps={steps}"),
                "finetune.checkpoint_every=1000000".into(),
            ],
        );
        c.args(["--env", "condo", "--train-type", "last2", "--meta"])
            .arg(&meta);
        c
    };
    let whole = tmp.path().join("whole");
    run_ok(&mut finetune(&whole, 40));

    let killed = tmp.path().join("killed");
    let mut child = finetune(&killed, 1_000_000).spawn().unwrap();
    let t0 = Instant::now();
    while state(&killed).is_none() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended by itself"
        );
        assert!(t0.elapsed().as_secs() < 240, "no first probe within 240 s");
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(step_of(&killed), 0, "{:?}", state(&killed));
    assert!(
        !killed.join("weights.safetensors").exists(),
        "the state came before any checkpoint"
    );
    finish(finetune(&killed, 40), &killed);

    let cfg = Config::from_toml(
        &std::fs::read_to_string(whole.join("config.toml")).unwrap(),
        &[],
    )
    .unwrap();
    let weights_of = |run: &Path| {
        let (m, _) = load_model(&cfg, &run.join("weights.safetensors")).unwrap();
        crate::common::weights(&m)
    };
    assert!(
        weights_of(&killed) == weights_of(&whole),
        "resumed from step 0, the run reaches other weights"
    );
}
