"""Batch-1 inference of navrl's exported graph in onnxruntime beside navrl's own acting
forward, on one core, rounds alternated (this machine is noisy): a figure, not a goal.

    cargo build --release --bin navrl --example act_cost
    python benches/onnx_peer.py paper [--rounds 5] [--threads 2] [--by-node] [--reps 5]

Both run pinned to the first THREADS cores (default 1) with that many threads: navrl's
`examples/act_cost` (which also saves the seeded weights it timed) and onnxruntime (intra-op
threads THREADS, inter-op 1) on the graph `navrl export --onnx` wrote from those weights.
Each side's cores busy (CPU time over wall time while it times its frames) print beside them.
`--by-node` also prints onnxruntime's own profile of the graph, node by node (medians of 30
runs), beside which `examples/act_ops` is navrl's. Each round takes a side's median of `--reps`
runs of 20 frames (raise it for the 64-px preset, whose frames take a fifth of a millisecond,
so that a round outlasts the host's hiccups).
"""

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import tempfile
import time

import numpy as np
import onnxruntime as ort


def cores(threads):
    return ",".join(str(c) for c in range(threads))


def navrl_ms(act, preset, threads, reps=5, save=None):
    cmd = ["taskset", "-c", cores(threads), act, preset, str(reps), "--threads", str(threads)]
    cmd += ["--save", save] if save else []
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env).stdout
    busy = re.search(r"([0-9.]+) cores busy", out)
    return float(re.search(r"([0-9.]+) ms", out).group(1)), float(busy.group(1)) if busy else None


def ort_ms(path, frame, threads, reps=5, n=20):
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    for _ in range(3):
        sess.run(["q_values"], {"frames": frame})
    times = []
    cpu0, wall0 = cpu_seconds(), time.perf_counter()
    for _ in range(reps):
        t = time.perf_counter()
        for _ in range(n):
            sess.run(["q_values"], {"frames": frame})
        times.append((time.perf_counter() - t) * 1e3 / n)
    busy = (cpu_seconds() - cpu0) / (time.perf_counter() - wall0)
    return statistics.median(times), busy


def cpu_seconds():
    """User and system CPU seconds of this process, every thread (onnxruntime's pool too)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def by_node(path, frame, threads, n=30):
    """onnxruntime's per-node kernel times (ms, median over n runs), in graph order."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.enable_profiling = True
    so.profile_file_prefix = os.path.join(os.path.dirname(path), "ort")
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    for _ in range(3):
        sess.run(["q_values"], {"frames": frame})
    sess.end_profiling()
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    for _ in range(n):
        sess.run(["q_values"], {"frames": frame})
    with open(sess.end_profiling()) as f:
        events = json.load(f)
    times, ops = {}, {}
    for e in events:
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            node = e["name"][: -len("_kernel_time")]
            times.setdefault(node, []).append(e["dur"] / 1e3)
            ops[node] = e["args"].get("op_name", "?")
    print(f"onnxruntime by node, {threads} thread(s), medians of {n} runs")
    print("| node | op | ms |")
    print("|---|---|---:|")
    total = 0.0
    for node, ts in times.items():
        m = statistics.median(ts)
        total += m
        print(f"| {node} | {ops[node]} | {m:.3f} |")
    print(f"| sum of medians | | {total:.3f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("preset")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--navrl", default="target/release/navrl")
    ap.add_argument("--act", default="target/release/examples/act_cost")
    ap.add_argument("--by-node", action="store_true")
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args()
    os.sched_setaffinity(0, set(range(a.threads)))
    with tempfile.TemporaryDirectory() as tmp:
        ck, graph = os.path.join(tmp, "w.safetensors"), os.path.join(tmp, "w.onnx")
        navrl_ms(a.act, a.preset, a.threads, save=ck)
        subprocess.run([a.navrl, "export", "--checkpoint", ck, "--onnx", graph], check=True,
                       capture_output=True)
        sess = ort.InferenceSession(graph, providers=["CPUExecutionProvider"])
        _, h, w, _ = sess.get_inputs()[0].shape
        frame = (np.arange(h * w * 3) * 31 % 251).astype(np.uint8).reshape(1, h, w, 3)
        ours, theirs = [], []
        for _ in range(a.rounds):
            ours.append(navrl_ms(a.act, a.preset, a.threads, a.reps))
            theirs.append(ort_ms(graph, frame, a.threads, a.reps))
        o, t = statistics.median(m for m, _ in ours), statistics.median(m for m, _ in theirs)
        busy = lambda runs: "-" if runs[0][1] is None else f"{statistics.median(b for _, b in runs):.2f}"
        print(f"| preset | threads | navrl acting forward (ms) | onnxruntime {ort.__version__} (ms) | navrl / ort | cores busy, navrl / ort |")
        print("|---|---:|---:|---:|---:|---|")
        print(f"| {a.preset} | {a.threads} | {o:.2f} | {t:.2f} | {o / t:.2f} | {busy(ours)} / {busy(theirs)} |")
        if a.by_node:
            by_node(graph, frame, a.threads)


if __name__ == "__main__":
    main()
