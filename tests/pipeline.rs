//! The transfer pipeline end to end on the tiny preset: train-meta, finetune per train type,
//! eval-msf, Ctrl-C and --resume, and bad checkpoints.

use std::path::Path;
use std::process::Command;

use navrl::config::Config;
use navrl::eval::{self as msf, Probe};
use navrl::model::{self, AlexNetDuel, TrainType};
use navrl::pipeline::{self, FinetuneArgs};
use navrl::sim::Library;
use navrl::store::{policy_weights, RunDir, RunState};

use crate::common::{state, wait_for_step, weights};

fn tiny(extra: &[&str]) -> Config {
    let mut o: Vec<String> = vec![
        "meta.steps=120".into(),
        "meta.switch_every=40".into(),
        "finetune.steps=80".into(),
        "finetune.e2e_steps=60".into(),
        "camera.renderer=cpu".into(),
    ];
    o.extend(extra.iter().map(|s| s.to_string()));
    Config::load("tiny", &o).unwrap()
}

/// A fresh fine-tune in Condo, normal actions.
fn condo_args<'a>(meta: &'a Path, out: &'a Path, train_type: TrainType) -> FinetuneArgs<'a> {
    FinetuneArgs {
        meta,
        env: "condo",
        train_type,
        out,
        resume: false,
        threshold_from: None,
    }
}

fn load(cfg: &Config, dir: &Path) -> AlexNetDuel {
    model::load(
        &dir.join("weights.safetensors"),
        &cfg.net_spec().unwrap(),
        &model::device_for(navrl::model::Backend::Flex).unwrap(),
    )
    .unwrap()
    .0
}

#[test]
fn meta_then_every_train_type_keeps_frozen_layers_bit_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tiny(&[]);
    let meta = tmp.path().join("meta");
    let s = pipeline::train_meta(&cfg, &meta, false).unwrap();
    assert!(s.finished && s.step == 120 && s.episodes > 0, "{s:?}");
    let meta_w = weights(&load(&cfg, &meta));
    for tt in ["e2e", "last4", "last3", "last2"] {
        let tt: TrainType = tt.parse().unwrap();
        let out = tmp.path().join(tt.to_string());
        let args = condo_args(&meta, &out, tt);
        let s = pipeline::finetune(&cfg, &args).unwrap();
        assert!(s.finished, "{tt}: {s:?}");
        let budget = if tt == TrainType::E2e { 60 } else { 80 };
        assert_eq!(s.step, budget, "{tt}: its own step budget");
        assert_probes_pick_the_best(&cfg, &out, &s, budget);
        let w = weights(&load(&cfg, &out));
        // Layers in order: 5 convs, then (fc_a, fc_v) for fc6..fc10.
        let frozen = match tt.frozen_fc_levels() {
            None => 0,
            Some(cut) => 5 + 2 * cut,
        };
        for (i, (a, b)) in w.iter().zip(&meta_w).enumerate() {
            if i < frozen {
                assert_eq!(a, b, "{tt}: tensor {i} is frozen and must be bit-identical");
            } else {
                assert_ne!(a, b, "{tt}: tensor {i} trains and must change");
            }
        }
    }
    let md = navrl::pipeline::report::report(tmp.path(), 5).unwrap();
    assert_eq!(md.matches("| finetune |").count(), 4, "{md}");
    assert!(tmp.path().join("returns.png").exists());
    let gif = tmp.path().join("flight.gif");
    let (_, steps) = navrl::picture::record_flight(
        &cfg,
        "condo",
        &load(&cfg, &tmp.path().join("last2")),
        0,
        30,
        &gif,
    )
    .unwrap();
    use image::AnimationDecoder;
    let frames = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&gif).unwrap(),
    ))
    .unwrap()
    .into_frames()
    .count();
    assert_eq!(frames, steps, "one GIF frame per step");
    let r = pipeline::msf_of(&cfg, Some(&tmp.path().join("last2")), "condo", 4).unwrap();
    assert_eq!(r.distances.len(), 4);
    assert!(r
        .distances
        .iter()
        .all(|d| *d >= 0.0 && *d <= cfg.eval.max_distance_m));
}

/// The tiny preset probes every 50 steps: at the start, at 50 and at the end. The best of
/// them is in best.safetensors, and flying the probe again gives the same score. Its best two
/// fly again from the confirmation poses, and the better of that flight is the run's policy.
fn assert_probes_pick_the_best(cfg: &Config, out: &Path, s: &RunState, budget: u64) {
    let dir = RunDir {
        path: out.to_path_buf(),
    };
    let probes = dir.probes().unwrap();
    let steps: Vec<u64> = probes.iter().map(|p| p.step).collect();
    assert_eq!(steps, vec![0, 50, budget]);
    let best = s.best.expect("a probing run has a best probe");
    let top = probes.iter().map(|p| p.msf_m).fold(f32::MIN, f32::max);
    assert_eq!(best.msf_m, top);
    let (m, h) = navrl::store::load_model(cfg, &dir.best_weights()).unwrap();
    assert_eq!(
        h.step, best.step,
        "best.safetensors holds the best probe's weights"
    );
    let lib = Library::load(&[] as &[&str]).unwrap();
    let mut probe = Probe::new(cfg, &lib, &["condo"], 50).unwrap();
    assert_eq!(probe.score(cfg, &m).unwrap(), best.msf_m);

    let mut ranked = probes.clone();
    ranked.sort_by(|a, b| b.msf_m.total_cmp(&a.msf_m));
    assert_eq!(
        s.candidates,
        ranked[..2],
        "the best two probes are the candidates"
    );
    let confirms = dir.confirms().unwrap();
    let flown: Vec<u64> = confirms.iter().map(|c| c.step).collect();
    assert_eq!(flown, vec![ranked[0].step, ranked[1].step]);
    let chosen = s.chosen.expect("a run with candidates is confirmed");
    let winner = confirms.iter().fold(
        confirms[0],
        |w, c| {
            if c.confirm_m > w.confirm_m {
                *c
            } else {
                w
            }
        },
    );
    assert_eq!(chosen, winner);
    assert_eq!(policy_weights(out), dir.policy());
    let (m, h) = navrl::store::load_policy(cfg, out).unwrap();
    assert_eq!(
        h.step, chosen.step,
        "policy.safetensors holds the chosen weights"
    );
    assert_eq!(
        probe.confirm_score(cfg, &lib, &m).unwrap(),
        chosen.confirm_m
    );
    let left = std::fs::read_dir(out)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            name.to_string_lossy().starts_with("candidate-")
        })
        .count();
    assert_eq!(left, 0, "a confirmed run keeps no candidate weights");
}

#[test]
fn probing_chooses_weights_but_does_not_change_training() {
    let tmp = tempfile::tempdir().unwrap();
    let meta = tmp.path().join("meta");
    pipeline::train_meta(&tiny(&["meta.steps=40"]), &meta, false).unwrap();
    let run = |every: &str| {
        let cfg = tiny(&[
            &format!("finetune.probe_every={every}"),
            "finetune.threshold_probe=false",
        ]);
        let out = tmp.path().join(format!("probe-{every}"));
        let args = condo_args(&meta, &out, TrainType::Last(3));
        let s = pipeline::finetune(&cfg, &args).unwrap();
        let episodes = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
        (s, episodes, weights(&load(&cfg, &out)), out)
    };
    let (plain, plain_eps, plain_w, plain_out) = run("0");
    let (probed, probed_eps, probed_w, _) = run("20");
    assert_eq!(plain_eps, probed_eps, "probes must not touch training");
    assert_eq!(plain_w, probed_w, "the last weights are the same");
    assert!(plain.best.is_none() && probed.best.is_some() && probed.chosen.is_some());
    assert_eq!(
        policy_weights(&plain_out),
        plain_out.join("weights.safetensors")
    );
}

/// Probes fly beside training, but lastK's threshold judges each episode end as if every
/// probe had flown at its step: the run stops at the first episode end after the first probe
/// that clears e2e's best probe where the return clears e2e's peak return too. Here the
/// return is met first and the probe that clears the bar is still flying when it is needed.
#[test]
fn the_threshold_waits_for_a_probe_in_flight_and_stops_where_it_would_have() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = |steps: &str| {
        let o: Vec<String> = [
            "seed=8",
            "camera.renderer=cpu",
            "meta.steps=40",
            "finetune.return_window=3",
            "finetune.probe_every=20",
            "finetune.e2e_steps=200",
            steps,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        Config::load("tiny", &o).unwrap()
    };
    let (meta, e2e, last4) = (
        tmp.path().join("meta"),
        tmp.path().join("e2e"),
        tmp.path().join("last4"),
    );
    pipeline::train_meta(&cfg("finetune.steps=200"), &meta, false).unwrap();
    let e2e_cfg = cfg("finetune.steps=200");
    let e2e_state = pipeline::finetune(&e2e_cfg, &condo_args(&meta, &e2e, TrainType::E2e)).unwrap();
    let args = FinetuneArgs {
        threshold_from: Some(&e2e),
        ..condo_args(&meta, &last4, TrainType::Last(4))
    };
    let s = pipeline::finetune(&cfg("finetune.steps=600"), &args).unwrap();
    let dir = |p: &Path| RunDir {
        path: p.to_path_buf(),
    };
    let returns = |p: &Path| -> Vec<(u64, f32)> {
        let e = dir(p).episodes().unwrap();
        e.iter().map(|e| (e.step, e.ret)).collect()
    };
    let e2e_returns: Vec<f32> = returns(&e2e).iter().map(|r| r.1).collect();
    let bar_return = navrl::store::peak_moving_average(&e2e_returns, 3).unwrap();
    let bar_probe = e2e_state.best.unwrap().msf_m;
    let cleared = dir(&last4)
        .probes()
        .unwrap()
        .into_iter()
        .find(|p| p.msf_m >= bar_probe)
        .expect("a probe clears the bar")
        .step;
    let mut seen = vec![];
    let mut return_met = None;
    let mut expected = None;
    for (step, r) in returns(&last4) {
        seen.push(r);
        let met = seen.len() >= 3 && navrl::store::moving_average(&seen, 3).unwrap() >= bar_return;
        if met {
            return_met.get_or_insert(step);
            if step > cleared && expected.is_none() {
                expected = Some(step);
            }
        }
    }
    assert_eq!(s.stop_reason, navrl::store::RunStop::Threshold);
    assert_eq!(Some(s.step), expected, "probe cleared at {cleared}");
    assert!(
        return_met < Some(cleared) && s.step < cleared + 20,
        "the case where the probe in flight decides: return met at {return_met:?}, probe at {cleared}, stop at {}",
        s.step
    );
}

#[test]
fn msf_starts_are_fixed_by_environment_and_seed() {
    let cfg = tiny(&[]);
    let lib = Library::load(&[] as &[&str]).unwrap();
    let a = msf::msf_starts(&cfg, &lib, "twisty", 10).unwrap();
    assert_eq!(a.len(), 10);
    assert_eq!(a, msf::msf_starts(&cfg, &lib, "twisty", 10).unwrap());
    assert_eq!(
        &a[..4],
        lib.get("twisty")
            .unwrap()
            .starts
            .iter()
            .map(|s| navrl::sim::DronePose {
                pos: navrl::sim::Vec3::new(s.x, s.y, 1.2),
                yaw: s.yaw_deg.to_radians()
            })
            .collect::<Vec<_>>()
            .as_slice()
    );
}

#[test]
fn bad_or_mismatched_meta_weights_are_rejected_with_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tiny(&[]);
    let out = tmp.path().join("ft");
    let missing = tmp.path().join("nothing");
    let args = condo_args(&missing, &out, TrainType::Last(2));
    let e = format!("{:#}", pipeline::finetune(&cfg, &args).unwrap_err());
    assert!(e.contains("no meta weights"), "{e}");

    let corrupt = tmp.path().join("corrupt");
    std::fs::create_dir_all(&corrupt).unwrap();
    std::fs::write(
        corrupt.join("weights.safetensors"),
        [1u8, 0, 0, 0, 0, 0, 0, 0, b'{'],
    )
    .unwrap();
    let args = FinetuneArgs {
        meta: &corrupt,
        ..args
    };
    let e = format!("{:#}", pipeline::finetune(&cfg, &args).unwrap_err());
    assert!(e.contains("corrupt") || e.contains("truncated"), "{e}");

    // Meta weights of the 3-action Tello network do not fit the 25-action grid.
    let tello = tiny(&["actions.kind=tello", "meta.steps=10"]);
    let meta3 = tmp.path().join("meta3");
    pipeline::train_meta(&tello, &meta3, false).unwrap();
    let args = FinetuneArgs {
        meta: &meta3,
        out: &tmp.path().join("ft2"),
        ..args
    };
    let e = format!("{:#}", pipeline::finetune(&cfg, &args).unwrap_err());
    assert!(e.contains("3 actions") && e.contains("25"), "{e}");
}

#[test]
fn ctrl_c_saves_and_resume_finishes_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("meta");
    let args = |resume: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_navrl"));
        c.args([
            "train-meta",
            "-c",
            "tiny",
            "--set",
            "meta.steps=100000",
            "--set",
            "meta.checkpoint_every=50",
            "--set",
            "camera.renderer=cpu",
            "--out",
        ])
        .arg(&out);
        if resume {
            c.arg("--resume");
        }
        c
    };
    let mut child = args(false).spawn().unwrap();
    wait_for_step(&out, 50);
    // SAFETY: plain kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = child.wait().unwrap();
    assert!(
        status.success(),
        "Ctrl-C must save and exit cleanly: {status:?}"
    );
    let s = state(&out).unwrap();
    assert_eq!(s["finished"], false);
    assert_eq!(s["stop_reason"], "interrupted");
    let interrupted_at = s["step"].as_u64().unwrap();
    assert!(interrupted_at >= 50);

    // Without --resume the unfinished run is not overwritten.
    let o = args(false).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));

    let o = Command::new(env!("CARGO_BIN_EXE_navrl"))
        .args([
            "train-meta",
            "-c",
            "tiny",
            "--set",
            &format!("meta.steps={}", interrupted_at + 30),
            "--set",
            "camera.renderer=cpu",
            "--resume",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = state(&out).unwrap();
    assert_eq!(s["finished"], true);
    assert_eq!(s["step"].as_u64().unwrap(), interrupted_at + 30);
}

#[test]
fn a_run_without_a_terminal_logs_its_progress() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_navrl"))
        .args(["train-meta", "-c", "tiny", "--set", "meta.steps=400"])
        .args(["--set", "camera.renderer=cpu", "--out"])
        .arg(tmp.path().join("meta"))
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{log}");
    let line = log
        .lines()
        .find(|l| l.contains("meta e2e: step 200/400 (50%)"));
    assert!(
        line.is_some_and(|l| l.contains("steps/s, ETA ") && l.contains("return")),
        "{log}"
    );
}

#[test]
fn profile_command_prints_the_cost_table() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_navrl"))
        .args(["profile", "-c", "tiny", "--iterations", "3", "--out"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let (cost, onboard) = text
        .split_once("On-board loop")
        .expect("the on-board table");
    assert_eq!(cost.matches("| last2 |").count(), 2, "{text}");
    assert!(text.contains("cached trunk") && text.contains("full forward"));
    // The roofline: the peak, and each training case's achieved rate beside it.
    assert!(
        cost.contains("Peak: ") && cost.contains("GFLOP/s a core"),
        "{text}"
    );
    let rate = |cell: &str| cell.split('(').next()?.trim().parse::<f64>().ok();
    let cols = |l: &str| l.split('|').map(str::to_string).collect::<Vec<_>>();
    for l in cost.lines().filter(|l| l.starts_with("| last2 |")) {
        assert!(rate(&cols(l)[11]).is_some_and(|g| g > 0.0), "{l}");
    }
    // Per train type a row on one core (where taskset pins) and one on every core, each with
    // a loop rate, the acting rate and the peak memory.
    let pinned = std::process::Command::new("taskset")
        .args(["-c", "0", "true"])
        .status()
        .is_ok_and(|s| s.success());
    for tt in ["e2e", "last4", "last3", "last2"] {
        let rows: Vec<Vec<String>> = onboard
            .lines()
            .filter(|l| l.starts_with(&format!("| {tt} |")))
            .map(cols)
            .collect();
        assert_eq!(rows.len(), 1 + usize::from(pinned), "{tt}: {text}");
        for r in &rows {
            let num = |i: usize| r[i].trim().parse::<f64>().ok();
            assert!(num(3).is_some_and(|h| h > 0.0), "{tt}: {text}");
            assert!(rate(&r[5]).is_some_and(|g| g > 0.0), "{tt}: {text}");
            assert!(num(7).is_some_and(|mb| mb > 0.0), "{tt}: {text}");
        }
        if pinned {
            assert_eq!(
                rows[0][2].trim(),
                "1",
                "{tt}: the pinned row runs on one core"
            );
        }
    }
    for f in ["profile.md", "profile.csv", "profile.png"] {
        assert!(tmp.path().join(f).exists(), "{f}");
    }
}

/// One row of the matrix at a budget that trains every cell in seconds.
fn small_matrix() -> (Config, Vec<(String, navrl::env::ActionVariant)>) {
    let cfg = tiny(&[
        "meta.steps=60",
        "finetune.steps=40",
        "finetune.e2e_steps=40",
        "eval.starts=3",
    ]);
    let rows = navrl::pipeline::experiment::parse_rows("condo:rotated").unwrap();
    (cfg, rows)
}

#[test]
fn experiment_writes_the_msf_table_in_the_papers_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, rows) = small_matrix();
    let md = navrl::pipeline::experiment::experiment(&cfg, tmp.path(), &rows, &[], false).unwrap();
    assert!(
        md.contains("| environment | action space | e2e | last4 | last3 | last2 | meta |"),
        "{md}"
    );
    assert!(md.contains("| condo | rotated |"), "{md}");
    for f in [
        "msf.md",
        "msf.csv",
        "msf_normalized.png",
        "returns.png",
        "meta",
        "condo-rotated-last3",
    ] {
        assert!(tmp.path().join(f).exists(), "{f}");
    }
    // A second call reuses every finished run and gives the same table.
    assert_eq!(
        navrl::pipeline::experiment::experiment(&cfg, tmp.path(), &rows, &[], false).unwrap(),
        md
    );
}

#[test]
fn experiment_over_seeds_gives_intervals_and_one_seed_is_the_plain_run() {
    let (cfg, rows) = small_matrix();
    let run = |seeds: &[u64]| {
        let dir = tempfile::tempdir().unwrap();
        let md = navrl::pipeline::experiment::experiment(&cfg, dir.path(), &rows, seeds, false);
        (dir, md.unwrap())
    };
    let (_plain, plain) = run(&[]);
    // The config's seed in its own folder is the same run, so the same table.
    let (one_dir, one) = run(&[cfg.seed]);
    assert_eq!(one, plain);
    assert!(one_dir
        .path()
        .join(format!("seed-{}/meta", cfg.seed))
        .exists());

    let (two_dir, two) = run(&[1, 2]);
    assert!(
        two.contains("2 seeds") && two.contains("across the seeds' means"),
        "{two}"
    );
    let dir = two_dir.path();
    for s in [1, 2] {
        assert!(
            dir.join(format!("seed-{s}/condo-rotated-last2")).exists(),
            "seed {s}"
        );
    }
    let weights = |s: u64| std::fs::read(dir.join(format!("seed-{s}/meta/weights.safetensors")));
    assert_ne!(
        weights(1).unwrap(),
        weights(2).unwrap(),
        "each seed has its own meta run"
    );
    // Every cell holds its interval; e2e over e2e is exactly 1 in every resample.
    let csv = std::fs::read_to_string(dir.join("msf.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .skip(2)
        .map(|x| x.parse().unwrap())
        .collect();
    let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap() - 2];
    for c in ["e2e", "last4", "last3", "last2", "meta"] {
        let (v, lo, hi) = (col(c), col(&format!("{c}_lo")), col(&format!("{c}_hi")));
        assert!(lo <= v && v <= hi, "{c}: {v} not in [{lo}, {hi}]");
        let (r, rlo, rhi) = (
            col(&format!("{c}_ratio")),
            col(&format!("{c}_ratio_lo")),
            col(&format!("{c}_ratio_hi")),
        );
        assert!(
            rlo <= r + 1e-9 && r <= rhi + 1e-9,
            "{c}: ratio {r} not in [{rlo}, {rhi}]"
        );
    }
    assert_eq!(
        (col("e2e_ratio"), col("e2e_ratio_lo"), col("e2e_ratio_hi")),
        (1.0, 1.0, 1.0)
    );
    // Finished runs are reused: the same table again.
    let again = navrl::pipeline::experiment::experiment(&cfg, dir, &rows, &[1, 2], false).unwrap();
    assert_eq!(again, two);
}

#[test]
fn meta_with_the_depth_loss_logs_it_and_its_weights_fine_tune_as_any() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tiny(&["meta.steps=200", "meta.aux_depth=2.0"]);
    let meta = tmp.path().join("meta");
    pipeline::train_meta(&cfg, &meta, false).unwrap();
    let steps = std::fs::read_to_string(meta.join("steps.jsonl")).unwrap();
    let line: serde_json::Value = serde_json::from_str(steps.lines().last().unwrap()).unwrap();
    let aux = line["aux_loss"].as_f64().unwrap();
    assert!(
        aux > 0.0 && aux < 1.0,
        "a mean squared error of normalised depths: {aux}"
    );
    let out = tmp.path().join("last2");
    let args = condo_args(&meta, &out, TrainType::Last(2));
    let s = pipeline::finetune(&cfg, &args).unwrap();
    assert!(s.finished, "{s:?}");
    let ft = std::fs::read_to_string(out.join("steps.jsonl")).unwrap_or_default();
    assert!(!ft.contains("aux_loss"), "fine-tunes train no depth head");
}
