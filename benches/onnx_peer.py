"""Batch-1 inference of navrl's exported graph in onnxruntime beside navrl's own acting
forward, on one core, rounds alternated (this machine is noisy): a figure, not a goal.

    cargo build --release --examples && cargo build --release
    python benches/onnx_peer.py paper [--rounds 5]

Both run pinned to core 0 with one thread: navrl's `examples/act_cost` (which also saves the
seeded weights it timed) and onnxruntime (intra- and inter-op threads 1) on the graph
`navrl export --onnx` wrote from those weights.
"""

import argparse
import os
import re
import statistics
import subprocess
import tempfile
import time

import numpy as np
import onnxruntime as ort


def navrl_ms(act, preset, save=None):
    cmd = ["taskset", "-c", "0", act, preset, "5"] + (["--save", save] if save else [])
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env).stdout
    return float(re.search(r"([0-9.]+) ms", out).group(1))


def ort_ms(path, frame, n=20):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    for _ in range(3):
        sess.run(["q_values"], {"frames": frame})
    times = []
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(n):
            sess.run(["q_values"], {"frames": frame})
        times.append((time.perf_counter() - t) * 1e3 / n)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("preset")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--navrl", default="target/release/navrl")
    ap.add_argument("--act", default="target/release/examples/act_cost")
    a = ap.parse_args()
    os.sched_setaffinity(0, {0})
    with tempfile.TemporaryDirectory() as tmp:
        ck, graph = os.path.join(tmp, "w.safetensors"), os.path.join(tmp, "w.onnx")
        navrl_ms(a.act, a.preset, save=ck)
        subprocess.run([a.navrl, "export", "--checkpoint", ck, "--onnx", graph], check=True,
                       capture_output=True)
        sess = ort.InferenceSession(graph, providers=["CPUExecutionProvider"])
        _, h, w, _ = sess.get_inputs()[0].shape
        frame = (np.arange(h * w * 3) * 31 % 251).astype(np.uint8).reshape(1, h, w, 3)
        ours, theirs = [], []
        for _ in range(a.rounds):
            ours.append(navrl_ms(a.act, a.preset))
            theirs.append(ort_ms(graph, frame))
        o, t = statistics.median(ours), statistics.median(theirs)
        print(f"| preset | navrl acting forward (ms) | onnxruntime {ort.__version__} (ms) | navrl / ort |")
        print("|---|---|---|---|")
        print(f"| {a.preset} | {o:.2f} | {t:.2f} | {o / t:.2f} |")


if __name__ == "__main__":
    main()
