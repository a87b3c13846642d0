#!/usr/bin/env python3
"""navrl's simulator beside ViZDoom (and MiniWorld where it is installed), on the same pinned core.

Each round runs every measurement once, alternating, so drift on a noisy machine hits all of
them alike; the medians and ratios are printed at the end.

    python3 -m venv /tmp/vizvenv && /tmp/vizvenv/bin/pip install vizdoom
    cargo build --release --example sim_rate
    /tmp/vizvenv/bin/pip install miniworld   # optional; runs headless through EGL
    /tmp/vizvenv/bin/python benches/vizdoom_peer.py [--rounds 5] [--seconds 3] [--core 1]

ViZDoom: its `basic.cfg` scenario at 256x192, RGB24 with the depth buffer, random actions,
one tic per step, new episode when one ends. navrl: `examples/sim_rate` (paper preset, condo,
physics + render + reward, random actions) at 227x227 and 64x64 with one drone on the pinned
core, and 16 drones on one core against 16 drones on every core.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time


def vizdoom_child(seconds: float) -> None:
    import random

    import tempfile

    import vizdoom as vzd

    os.chdir(tempfile.gettempdir())  # ViZDoom writes its _vizdoom.ini into the working folder
    game = vzd.DoomGame()
    game.load_config(os.path.join(vzd.scenarios_path, "basic.cfg"))
    game.set_screen_resolution(vzd.ScreenResolution.RES_256X192)
    game.set_screen_format(vzd.ScreenFormat.RGB24)
    game.set_depth_buffer_enabled(True)
    game.set_window_visible(False)
    game.set_sound_enabled(False)
    game.init()
    buttons = game.get_available_buttons_size()
    actions = [[int(i == k) for i in range(buttons)] for k in range(buttons)]
    rng = random.Random(1)
    game.new_episode()

    def step() -> None:
        if game.is_episode_finished():
            game.new_episode()
        game.make_action(rng.choice(actions))
        state = game.get_state()
        if state is not None:
            # Touch both buffers, as a learner reading them would.
            _ = state.screen_buffer[0, 0], state.depth_buffer[0, 0]

    warm = time.perf_counter()
    while time.perf_counter() - warm < 0.3:
        step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    print(f"env_steps_per_s={n / (time.perf_counter() - t0):.0f}")


def miniworld_child(seconds: float) -> None:
    import pyglet

    # No display here: EGL off-screen (Mesa's llvmpipe without a GPU).
    pyglet.options["headless"] = True
    import gymnasium as gym
    import miniworld  # noqa: F401  (registers the environments)

    env = gym.make("MiniWorld-Hallway-v0", obs_width=227, obs_height=227)
    print(f"env_steps_per_s={random_steps_per_s(env, seconds):.0f}")


def random_steps_per_s(env, seconds: float) -> float:
    """A Gymnasium env's steps per second under random actions, reset when an episode ends."""
    env.reset(seed=1)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
        n += 1
    return n / (time.perf_counter() - t0)


def rate(cmd: list, core: str | None) -> float | None:
    if core is not None:
        cmd = ["taskset", "-c", core] + cmd
    out = subprocess.run(cmd, capture_output=True, text=True)
    for word in out.stdout.split():
        if word.startswith("env_steps_per_s="):
            return float(word.split("=", 1)[1])
    sys.stderr.write(f"no rate from {' '.join(cmd)}:\n{out.stdout}{out.stderr[-2000:]}\n")
    return None


def alternate(cases: dict, rounds: int, seconds: float) -> dict:
    """Runs every case once a round, alternating, and prints each round and the medians;
    returns the medians (cases that never printed a rate are left out)."""
    got = {k: [] for k in cases}
    for r in range(rounds):
        for name, (cmd, core) in cases.items():
            v = rate(cmd, core)
            if v is not None:
                got[name].append(v)
        print(f"round {r + 1}/{rounds}: " + " | ".join(f"{k}: {v[-1]:.0f}" for k, v in got.items() if v))
    med = {k: statistics.median(v) for k, v in got.items() if v}
    width = max(map(len, med), default=0)
    print(f"\nmedians over {rounds} rounds ({seconds} s each), env steps/s:")
    for k, v in med.items():
        print(f"  {k:<{width}} {v:>8.0f}   (min {min(got[k]):.0f}, max {max(got[k]):.0f})")
    return med


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--core", default="1", help="the core everything single-core is pinned to")
    ap.add_argument("--navrl", default="target/release/examples/sim_rate")
    ap.add_argument("--child", choices=["vizdoom", "miniworld"], help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child == "vizdoom":
        return vizdoom_child(a.seconds)
    if a.child == "miniworld":
        return miniworld_child(a.seconds)

    s = str(a.seconds)
    me = [sys.executable, os.path.abspath(__file__), "--seconds", s, "--child"]
    cases = {
        "vizdoom 256x192 rgb+depth, 1 core": (me + ["vizdoom"], a.core),
        "navrl 227x227 rgb+depth, 1 core": ([a.navrl, "227", "1", "cpu", s], a.core),
        "navrl 64x64 rgb+depth, 1 core": ([a.navrl, "64", "1", "cpu", s], a.core),
        "navrl 227x227, 16 drones, 1 core": ([a.navrl, "227", "16", "cpu", s], a.core),
        "navrl 227x227, 16 drones, all cores": ([a.navrl, "227", "16", "cpu", s], None),
    }
    import importlib.util

    if importlib.util.find_spec("miniworld") is not None:
        cases["miniworld hallway 227x227, 1 core"] = (me + ["miniworld"], a.core)
    else:
        print("miniworld not installed (pip install miniworld): not measured")
    med = alternate(cases, a.rounds, a.seconds)
    vz = med.get("vizdoom 256x192 rgb+depth, 1 core")
    n227 = med.get("navrl 227x227 rgb+depth, 1 core")
    if vz and n227:
        print(f"navrl 227x227 / vizdoom, one pinned core: {n227 / vz:.2f}x")
    one, all_ = med.get("navrl 227x227, 16 drones, 1 core"), med.get("navrl 227x227, 16 drones, all cores")
    if one and all_:
        print(f"16 drones, all cores / one core: {all_ / one:.2f}x")
    mw = med.get("miniworld hallway 227x227, 1 core")
    if mw and n227:
        print(f"navrl 227x227 / miniworld, one pinned core: {n227 / mw:.2f}x")


if __name__ == "__main__":
    main()
