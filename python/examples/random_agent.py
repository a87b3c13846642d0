"""Sixteen drones flying random actions in navrl's condo, through Gymnasium's vector API.

    python python/examples/random_agent.py [--env condo] [--num-envs 16] [--steps 2000]
"""

import argparse
import time

import numpy as np

import navrl


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="condo")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--preset", default="cpu")
    args = p.parse_args()
    envs = navrl.VectorEnv(env=args.env, num_envs=args.num_envs, preset=args.preset, seed=1)
    envs.reset(seed=1)
    flights = []
    t0 = time.perf_counter()
    for _ in range(args.steps // args.num_envs):
        _, _, terminated, _, info = envs.step(envs.action_space.sample())
        flights.extend(info["distance_m"][terminated].tolist())
    dt = time.perf_counter() - t0
    steps = (args.steps // args.num_envs) * args.num_envs
    print(f"{steps} drone steps in {dt:.2f} s ({steps / dt:.0f} steps/s, renderer: {envs.renderer})")
    if flights:
        print(f"{len(flights)} crashes; random safe flight {np.mean(flights):.2f} m (std {np.std(flights):.2f} m)")


if __name__ == "__main__":
    main()
