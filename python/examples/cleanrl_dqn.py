"""A CleanRL-style single-file DQN on navrl.VectorEnv: a Nature-CNN Q-network in PyTorch on the
drones' RGB frames, a uniform replay buffer, a target network and a linear epsilon schedule.
It prints the mean safe flight (metres flown before a crash) of its episodes as it trains.

    pip install torch
    python python/examples/cleanrl_dqn.py [--env condo] [--num-envs 8] [--steps 40000]

Next-step autoreset: the step after an end returns the new episode's first frame, and its
transition (from the last frame of one episode to the first of the next) is not stored.
"""

import argparse
import random
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

import navrl


class QNetwork(nn.Module):
    def __init__(self, shape, actions):
        super().__init__()
        c = shape[2]
        self.net = nn.Sequential(
            nn.Conv2d(c, 32, 8, 4), nn.ReLU(), nn.Conv2d(32, 64, 4, 2), nn.ReLU(),
            nn.Conv2d(64, 64, 3, 1), nn.ReLU(), nn.Flatten(),
        )
        with torch.no_grad():
            n = self.net(torch.zeros(1, c, shape[0], shape[1])).shape[1]
        self.head = nn.Sequential(nn.Linear(n, 512), nn.ReLU(), nn.Linear(512, actions))

    def forward(self, x):
        return self.head(self.net(x.permute(0, 3, 1, 2).float() / 255.0))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="condo")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=40_000, help="drone steps in all")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--buffer", type=int, default=50_000)
    p.add_argument("--learning-starts", type=int, default=2_000)
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--target-every", type=int, default=1_000)
    p.add_argument("--explore-fraction", type=float, default=0.3)
    args = p.parse_args()
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)

    envs = navrl.VectorEnv(env=args.env, num_envs=args.num_envs, preset="cpu", seed=args.seed, observation="rgb")
    shape, n_actions, k = envs.single_observation_space.shape, envs.single_action_space.n, args.num_envs
    q, target = QNetwork(shape, n_actions), QNetwork(shape, n_actions)
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=args.lr)
    obs_buf = np.zeros((args.buffer, *shape), np.uint8)
    next_buf = np.zeros_like(obs_buf)
    act_buf = np.zeros(args.buffer, np.int64)
    rew_buf = np.zeros(args.buffer, np.float32)
    done_buf = np.zeros(args.buffer, np.float32)
    size = pos = 0

    obs, _ = envs.reset(seed=args.seed)
    fresh = np.zeros(k, dtype=bool)  # this step resets: its transition is not stored
    flights, t0 = [], time.perf_counter()
    iterations = args.steps // k
    for it in range(iterations):
        step = it * k
        eps = max(0.05, 1.0 - step / (args.explore_fraction * args.steps) * 0.95)
        if random.random() < eps:
            actions = envs.action_space.sample()
        else:
            with torch.no_grad():
                actions = q(torch.from_numpy(obs)).argmax(1).numpy()
        next_obs, reward, terminated, truncated, info = envs.step(actions)
        for i in np.flatnonzero(~fresh):
            obs_buf[pos], next_buf[pos], act_buf[pos] = obs[i], next_obs[i], actions[i]
            rew_buf[pos], done_buf[pos] = reward[i], float(terminated[i])
            pos, size = (pos + 1) % args.buffer, min(size + 1, args.buffer)
        flights.extend(info["distance_m"][terminated].tolist())
        fresh = terminated | truncated
        obs = next_obs

        if step >= args.learning_starts and size >= args.batch:
            idx = np.random.randint(0, size, args.batch)
            with torch.no_grad():
                best = target(torch.from_numpy(next_buf[idx])).max(1).values
                y = torch.from_numpy(rew_buf[idx]) + args.gamma * best * (1 - torch.from_numpy(done_buf[idx]))
            pred = q(torch.from_numpy(obs_buf[idx])).gather(1, torch.from_numpy(act_buf[idx])[:, None]).squeeze(1)
            loss = F.smooth_l1_loss(pred, y)
            opt.zero_grad()
            loss.backward()
            opt.step()
        if (it + 1) % max(1, args.target_every // k) == 0:
            target.load_state_dict(q.state_dict())
        if (it + 1) % max(1, 5_000 // k) == 0 or it + 1 == iterations:
            recent = flights[-50:]
            print(f"step {step + k:>7}: eps {eps:.2f}, mean safe flight of the last {len(recent)} episodes "
                  f"{np.mean(recent) if recent else 0.0:.2f} m, {(step + k) / (time.perf_counter() - t0):.0f} steps/s")


if __name__ == "__main__":
    main()
