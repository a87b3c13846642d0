"""Stable-Baselines3's DQN (CNN policy) on one navrl drone at 64 px, evaluated before and after
training by the mean safe flight of its episodes (metres flown before the crash).

    pip install stable-baselines3    # pulls torch
    python python/examples/sb3_dqn.py [--env condo] [--steps 20000]
"""

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN

import navrl  # noqa: F401  (registers navrl/...-v0)


def safe_flight(model, env, episodes, seed):
    flights = []
    obs, _ = env.reset(seed=seed)
    while len(flights) < episodes:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            flights.append(info["distance_m"])
            obs, _ = env.reset()
    return float(np.mean(flights)), float(np.std(flights))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="Condo")
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--episodes", type=int, default=30)
    args = p.parse_args()
    make = lambda: gym.make(f"navrl/{args.env}-v0", preset="cpu", observation="rgb", max_episode_steps=200)
    model = DQN("CnnPolicy", make(), buffer_size=20_000, learning_starts=1_000, exploration_fraction=0.3,
                target_update_interval=500, train_freq=4, seed=1, verbose=0)
    before = safe_flight(model, make(), args.episodes, seed=100)
    model.learn(total_timesteps=args.steps, progress_bar=False)
    after = safe_flight(model, make(), args.episodes, seed=100)
    print(f"SB3 DQN in navrl/{args.env}-v0: mean safe flight {before[0]:.2f} m (std {before[1]:.2f}) before, "
          f"{after[0]:.2f} m (std {after[1]:.2f}) after {args.steps} steps")


if __name__ == "__main__":
    main()
