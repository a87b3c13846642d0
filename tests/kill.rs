//! Every write survives a kill: `navrl train-meta`, `finetune` and `experiment --task` are
//! SIGKILLed at 50 random moments between them (saves every few steps, so many kills land in
//! one), and after every kill each file of the run is whole (the config, the state, every
//! weights file, the metrics), and `--resume` goes on from it; at the end a resumed run
//! finishes. (A resumed run refills its replay from empty, so it does not reach the weights an
//! uninterrupted run reaches; the test holds it to a valid, finished run.)

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use navrl::config::Config;
use navrl::store::{load_model, RunDir};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

mod common;
use common::{run_ok, state};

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

/// Every file a run directory holds is whole: each parses, each weights file loads.
fn assert_whole(run: &Path) -> usize {
    let dir = RunDir {
        path: run.to_path_buf(),
    };
    let Ok(cfg_text) = std::fs::read_to_string(run.join("config.toml")) else {
        return 0; // killed before the run directory had anything in it
    };
    let cfg = Config::from_toml(&cfg_text, &[]).expect("config.toml is whole");
    let st = dir.state_if_any().expect("state.json is whole");
    dir.episodes().expect("episodes.jsonl is whole");
    dir.probes().expect("probes.jsonl is whole");
    dir.confirms().expect("confirm.jsonl is whole");
    let mut parts = 0;
    for e in std::fs::read_dir(run).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".part") {
            parts += 1; // a save the kill cut short, never read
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

/// Runs `cmd` (with `--resume`) `kills` times, each SIGKILLed after a random moment, checking
/// the run after each; returns how many kills cut a save short.
fn kill_repeatedly(
    mut cmd: impl FnMut() -> Command,
    run: &Path,
    kills: usize,
    seed: u64,
    after_ms: std::ops::Range<u64>,
) -> usize {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut in_saves = 0;
    for k in 0..kills {
        let mut child = cmd().arg("--resume").spawn().unwrap();
        let at = Duration::from_millis(rng.random_range(after_ms.clone()));
        let t0 = Instant::now();
        while t0.elapsed() < at {
            if let Some(status) = child.try_wait().unwrap() {
                let err = child.wait_with_output().unwrap().stderr;
                panic!(
                    "kill {k}: the run ended by itself ({status}): {}",
                    String::from_utf8_lossy(&err)
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        in_saves += usize::from(assert_whole(run) > 0);
    }
    in_saves
}

/// Resumes the run once more with a budget a little past where it got, to its end.
fn finish(mut cmd: Command, run: &Path) {
    run_ok(cmd.arg("--resume"));
    let s = state(run).expect("a finished run has a state");
    assert_eq!(s["finished"], true, "{s}");
    assert_eq!(
        assert_whole(run),
        0,
        "a resumed run removes what a kill left half written"
    );
}

fn step_of(run: &Path) -> u64 {
    state(run).and_then(|s| s["step"].as_u64()).unwrap_or(0)
}

#[test]
fn fifty_kills_leave_whole_runs_that_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let meta: PathBuf = tmp.path().join("meta");
    let mut in_saves = kill_repeatedly(
        || command(&["train-meta"], &meta, &[]),
        &meta,
        20,
        1,
        100..2500,
    );
    let budget = format!("meta.steps={}", step_of(&meta) + 30);
    finish(command(&["train-meta"], &meta, &[budget]), &meta);

    let ft = tmp.path().join("condo-last2");
    let finetune = |extra: &[String]| {
        let mut c = command(&["finetune"], &ft, extra);
        c.args(["--env", "condo", "--train-type", "last2", "--meta"])
            .arg(&meta);
        c
    };
    in_saves += kill_repeatedly(|| finetune(&[]), &ft, 20, 2, 100..2500);
    finish(
        finetune(&[format!("finetune.steps={}", step_of(&ft) + 30)]),
        &ft,
    );

    // A task of the experiment's job graph, under its claim: each kill leaves the claim
    // behind, and the next task takes it over once stale.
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
    // Each task first waits out the killed one's claim (up to its 2 s poll): later kills.
    in_saves += kill_repeatedly(|| task(&[]), &run, 10, 3, 2500..5000);
    let budget = format!("meta.steps={}", step_of(&run) + 30);
    finish(task(&[budget]), &run);
    eprintln!("{in_saves} of 50 kills cut a save short");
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
        common::weights(&m)
    };
    assert!(
        weights_of(&killed) == weights_of(&whole),
        "resumed from step 0, the run reaches other weights"
    );
}
