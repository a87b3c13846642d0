//! `navrl export --onnx`: the graph run by tract gives navrl's own Q-values on the same frames
//! (the tiny, cpu and paper presets, and a lastK checkpoint), its metadata is the checkpoint's
//! header, and a malformed checkpoint is a clear error. onnxruntime and `onnx.checker` check
//! the same files in `tests/python.sh`.

use std::path::Path;

use navrl::config::Config;
use navrl::model::{self, frames_to_tensor, AlexNetDuel, TrainType};
use navrl::pipeline::export::{export_onnx, Source};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use tract_onnx::prelude::*;

/// Random frames, seeded.
fn frames(n: usize, h: usize, w: usize) -> Vec<u8> {
    let mut rng = StdRng::seed_from_u64(9);
    (0..n * h * w * 3).map(|_| rng.random()).collect()
}

/// A checkpoint of `preset`'s network with seeded weights, trained as `tt` says.
fn checkpoint(dir: &Path, preset: &str, tt: TrainType) -> (Config, std::path::PathBuf) {
    let cfg = Config::load(preset, &[]).unwrap();
    let spec = cfg.net_spec().unwrap();
    let device = model::device_of(&cfg.model).unwrap();
    let m = AlexNetDuel::init(&spec, 5, &device);
    let p = dir.join(format!("{preset}-{tt}.safetensors"));
    model::save(&m, &navrl::store::header(&cfg, &spec, tt, 123), &p).unwrap();
    (cfg, p)
}

fn assert_same_q(preset: &str, tt: TrainType, n: usize) {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, ck) = checkpoint(tmp.path(), preset, tt);
    let out = tmp.path().join("policy.onnx");
    let (_, h) = export_onnx(Source::Checkpoint(&ck), &out).unwrap();
    let [hh, ww] = h.net.input;
    let data = frames(n, hh, ww);
    let device = model::device_of(&cfg.model).unwrap();
    let (m, _) = model::load(&ck, &h.net, &device).unwrap();
    let views: Vec<&[u8]> = data.chunks(hh * ww * 3).collect();
    let ours: Vec<f32> = m
        .forward(frames_to_tensor(&views, ww, hh, &device))
        .into_data()
        .iter::<f32>()
        .collect();

    let plan = tract_onnx::onnx()
        .model_for_path(&out)
        .unwrap()
        .with_input_fact(0, u8::fact([n, hh, ww, 3]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let input: Tensor = tract_ndarray::Array4::from_shape_vec((n, hh, ww, 3), data)
        .unwrap()
        .into();
    let result = plan.run(tvec!(input.into())).unwrap();
    let theirs: Vec<f32> = result[0]
        .to_plain_array_view::<f32>()
        .unwrap()
        .iter()
        .copied()
        .collect();
    assert_eq!(theirs.len(), n * h.actions);
    let scale = ours.iter().fold(0f32, |a, v| a.max(v.abs())).max(1e-6);
    let worst = ours
        .iter()
        .zip(&theirs)
        .map(|(a, b)| (a - b).abs() / scale)
        .fold(0f32, f32::max);
    eprintln!("{preset} {tt}: {n} frames, max |navrl - tract| / max |Q| = {worst:.2e}");
    assert!(worst < 1e-4, "{preset} {tt}: {worst}");
}

#[test]
fn tract_runs_the_exported_tiny_and_cpu_graphs_to_navrls_q_values() {
    assert_same_q("tiny", TrainType::E2e, 32);
    assert_same_q("cpu", TrainType::Last(2), 32);
}

#[test]
fn tract_runs_the_exported_paper_graph_to_navrls_q_values() {
    assert_same_q("paper", TrainType::E2e, 32);
}

#[test]
fn a_malformed_checkpoint_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.safetensors");
    std::fs::write(&bad, b"not a checkpoint at all").unwrap();
    let out = tmp.path().join("x.onnx");
    let e = format!(
        "{:#}",
        export_onnx(Source::Checkpoint(&bad), &out).unwrap_err()
    );
    assert!(e.contains("bad.safetensors"), "{e}");
    assert!(!out.exists());
    let e = format!(
        "{:#}",
        export_onnx(Source::Run(&tmp.path().join("no-run")), &out).unwrap_err()
    );
    assert!(e.contains("no-run"), "{e}");
}
