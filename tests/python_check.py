"""navrl's files read by the Python tools people use: TensorBoard's own reader on a run's
event file, onnx's checker and onnxruntime on an exported policy.

    python_check.py tensorboard RUN_DIR [RUN_DIR...]
    python_check.py onnx MODEL.onnx [MODEL.onnx...]   (with MODEL.frames.u8 and MODEL.q.f32)
"""

import json
import os
import shutil
import sys
import tempfile

import numpy as np

SCALARS = [
    "episode/return", "episode/return_ma", "episode/length", "episode/distance_m",
    "train/loss", "train/td_abs", "train/epsilon", "train/lr", "replay/fill",
    "perf/env_steps_per_s", "perf/train_steps_per_s", "crashes/too_close", "crashes/contact",
]


def accumulator(path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    acc = EventAccumulator(path, size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    return acc


def check_tensorboard(run):
    acc = accumulator(run)
    tags = acc.Tags()
    missing = [t for t in SCALARS if t not in tags["scalars"]]
    assert not missing, f"{run}: no {missing} in {tags['scalars']}"
    assert "camera/q_values" in tags["images"], tags["images"]
    for t in tags["scalars"]:
        steps = [e.step for e in acc.Scalars(t)]
        assert all(a <= b for a, b in zip(steps, steps[1:])), f"{run} {t}: {steps}"
    with open(os.path.join(run, "episodes.jsonl")) as f:
        returns = [json.loads(l)["return"] for l in f if l.strip()]
    tb = [e.value for e in acc.Scalars("episode/return")]
    assert np.allclose(tb, np.float32(returns)), f"{run}: {tb[:5]} vs {returns[:5]}"
    with open(os.path.join(run, "steps.jsonl")) as f:
        losses = {s["step"]: s["loss"] for s in map(json.loads, f) if s.get("loss") is not None}
    tb_loss = {e.step: e.value for e in acc.Scalars("train/loss")}
    for step, loss in losses.items():
        assert np.isclose(tb_loss[step], np.float32(loss)), (step, tb_loss[step], loss)

    # A write cut short: the records before it still read.
    events = [f for f in os.listdir(run) if f.startswith("events.out.tfevents.")]
    assert len(events) == 1, events
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(os.path.join(run, events[0]), tmp)
        p = os.path.join(tmp, events[0])
        size = os.path.getsize(p)
        with open(p, "r+b") as f:
            f.truncate(size - 7)
        torn = accumulator(tmp)
        n = len(torn.Scalars("episode/return"))
        assert n >= len(tb) - 1, (n, len(tb))
    print(f"tensorboard: {run}: {len(tags['scalars'])} scalar tags, {len(tb)} episodes, "
          f"steps monotonic, values equal to the JSON lines; a torn tail keeps {n} episodes")


def check_onnx(path):
    import onnx
    import onnxruntime as ort
    m = onnx.load(path)
    onnx.checker.check_model(m, full_check=True)
    meta = {p.key: p.value for p in m.metadata_props}
    for k in ["navrl_version", "preset", "actions", "train_type", "step"]:
        assert k in meta, meta
    actions = int(meta["actions"])
    sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    inp = sess.get_inputs()[0]
    _, h, w, _ = inp.shape
    base = path[: -len(".onnx")]
    frames = np.fromfile(base + ".frames.u8", dtype=np.uint8).reshape(-1, h, w, 3)
    want = np.fromfile(base + ".q.f32", dtype=np.float32).reshape(len(frames), actions)
    got = sess.run(["q_values"], {"frames": frames})[0]
    scale = max(np.abs(want).max(), 1e-6)
    worst = float(np.abs(got - want).max() / scale)
    assert worst < 1e-4, f"{path}: {worst}"
    one = sess.run(["q_values"], {"frames": frames[:1]})[0]
    assert np.allclose(one, got[:1], rtol=1e-5, atol=1e-6 * scale), "batch 1 differs"
    print(f"onnx: {path} ({meta['preset']}, {meta['train_type']}): checker passes, "
          f"onnxruntime on {len(frames)} frames max |ort - navrl| / max |Q| = {worst:.1e}")


def main():
    what, paths = sys.argv[1], sys.argv[2:]
    for p in paths:
        {"tensorboard": check_tensorboard, "onnx": check_onnx}[what](p)


if __name__ == "__main__":
    main()
