#!/usr/bin/env python3
"""navrl's VectorEnv from Python beside the same work in Rust, and beside ViZDoom's Gymnasium
environments vectorised by Gymnasium, in one run on the same cores.

Each round runs every measurement once, alternating, so drift on a noisy machine hits all of
them alike; medians and ratios are printed at the end.

    pip install ./python                           # navrl, release build, into this venv
    pip install vizdoom                            # the peer (optional)
    cargo build --release --example sim_rate
    python benches/python_peer.py [--rounds 5] [--seconds 3] [--envs 16]

navrl: condo, paper preset at 64 and 227 px with the column renderer, random actions,
observations RGB + depth handed to numpy each step (Python) against `examples/sim_rate`
(Rust, the same drones, no observation handed anywhere). ViZDoom: `VizdoomBasic-v1` (its
Gymnasium wrapper, 256x192 RGB with depth) in Gymnasium's SyncVectorEnv on one core and
AsyncVectorEnv (one process per env) on every core, with the same number of envs.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vizdoom_peer import alternate  # noqa: E402  (the same rounds, medians and printout)


def lcg_actions(num: int, n_actions: int):
    """examples/sim_rate's action sequence (its LCG, drone by drone), so both sides fly the
    same flights and pay for the same crashes."""
    import numpy as np

    x = 0x2545F4914F6CDD1D
    mask = (1 << 64) - 1
    while True:
        out = np.empty(num, dtype=np.int64)
        for i in range(num):
            x = (x * 6364136223846793005 + 1) & mask
            out[i] = (x >> 33) % n_actions
        yield out


def steps_per_s(envs, seconds: float, actions=None) -> float:
    if actions is None:
        actions = (envs.action_space.sample() for _ in iter(int, 1))
        envs.reset(seed=1)
    # navrl's drones stand at their starts once built, as sim_rate's do: no reset re-draws them.
    warm = time.perf_counter()
    while time.perf_counter() - warm < 0.3:
        envs.step(next(actions))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        envs.step(next(actions))
        n += envs.num_envs
    return n / (time.perf_counter() - t0)


def navrl_child(size: int, envs: int, seconds: float) -> None:
    import navrl

    v = navrl.VectorEnv(env="condo", num_envs=envs, preset="paper",
                        config={"camera.renderer": "cpu", "camera.width": size, "camera.height": size})
    actions = lcg_actions(envs, v.single_action_space.n)
    print(f"env_steps_per_s={steps_per_s(v, seconds, actions):.0f}")


def vizdoom_child(envs: int, seconds: float, asynchronous: bool) -> None:
    import tempfile

    import gymnasium as gym
    from vizdoom import gymnasium_wrapper  # noqa: F401  (registers Vizdoom*-v1)

    os.chdir(tempfile.gettempdir())  # ViZDoom writes its _vizdoom.ini into the working folder
    make = gym.vector.AsyncVectorEnv if asynchronous else gym.vector.SyncVectorEnv
    v = make([lambda: gym.make("VizdoomBasic-v1") for _ in range(envs)])
    print(f"env_steps_per_s={steps_per_s(v, seconds):.0f}")
    v.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--core", default="1", help="the core the one-core cases are pinned to")
    ap.add_argument("--navrl", default="target/release/examples/sim_rate")
    ap.add_argument("--child", choices=["navrl", "vizdoom", "vizdoom-async"], help=argparse.SUPPRESS)
    ap.add_argument("--size", type=int, default=64, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child == "navrl":
        return navrl_child(a.size, a.envs, a.seconds)
    if a.child:
        return vizdoom_child(a.envs, a.seconds, a.child == "vizdoom-async")

    s, e = str(a.seconds), str(a.envs)
    me = [sys.executable, os.path.abspath(__file__), "--seconds", s, "--envs", e, "--child"]
    cases = {}
    for size in (64, 227):
        for core, where in ((a.core, "1 core"), (None, "all cores")):
            cases[f"navrl python {size}px, {e} drones, {where}"] = (me + ["navrl", "--size", str(size)], core)
            cases[f"navrl rust {size}px, {e} drones, {where}"] = ([a.navrl, str(size), e, "cpu", s], core)
    import importlib.util

    if importlib.util.find_spec("vizdoom") is not None:
        cases[f"vizdoom sync 256x192, {e} envs, 1 core"] = (me + ["vizdoom"], a.core)
        cases[f"vizdoom async 256x192, {e} envs, all cores"] = (me + ["vizdoom-async"], None)
    else:
        print("vizdoom not installed (pip install vizdoom): not measured")
    med = alternate(cases, a.rounds, a.seconds)
    for size in (64, 227):
        for where in ("1 core", "all cores"):
            py = med.get(f"navrl python {size}px, {e} drones, {where}")
            rs = med.get(f"navrl rust {size}px, {e} drones, {where}")
            if py and rs:
                print(f"python overhead {size}px, {where}: {100 * (1 - py / rs):.1f} % (python/rust {py / rs:.3f})")
    for where, kind in (("1 core", "sync"), ("all cores", "async")):
        py = med.get(f"navrl python 64px, {e} drones, {where}")
        vz = med.get(f"vizdoom {kind} 256x192, {e} envs, {where}")
        if py and vz:
            print(f"navrl python 64px / vizdoom {kind}, {where}: {py / vz:.2f}x")


if __name__ == "__main__":
    main()
