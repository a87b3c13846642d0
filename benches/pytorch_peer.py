"""The PyTorch peer of `cargo bench --bench learn`: the same AlexNetDuel (read from a navrl
preset), the same Double-DQN training step (online and target forward on s', online forward
on s, importance-weighted Huber, backward, Adam), batch 32, on the CPU.

    python benches/pytorch_peer.py configs/cpu.toml [--steps 20]
    python benches/pytorch_peer.py configs/cpu.toml --navrl target/release/examples/step_cost

The second form alternates navrl's `examples/step_cost` and PyTorch for `--rounds` rounds (this
machine is noisy) and prints the medians and the median per-round ratio. The third,

    python benches/pytorch_peer.py configs/paper.toml --act target/release/examples/act_cost [--threads 2]

does the same for the batch-1 forward (one frame standardised and through the network, as a
drone acts), both sides pinned to the first THREADS cores with that many threads.

Prints ms per training step for e2e, last4 and last2 on the paper's path (full forward,
frozen layers without gradients) and last2 on the cached path (the head only, from stored
trunk features) -- the rows navrl's bench prints, so the two can be compared line by line.
"""

import argparse
import os
import subprocess
import time
import tomllib

import torch
from torch import nn

FC_LEVELS = 5


class AlexNetDuel(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        m = cfg["model"]
        h, w = cfg["camera"]["height"], cfg["camera"]["width"]
        a = cfg["actions"]
        actions = 3 if a["kind"] == "tello" else a["grid"] ** 2
        layers, c = [], 3
        for i, (out, k, s, p) in enumerate(m["conv"], start=1):
            layers += [nn.Conv2d(c, out, k, s, p), nn.ReLU()]
            if i in m["pool_after"]:
                layers.append(nn.MaxPool2d(3, 2))
            c = out
        self.convs = nn.Sequential(*layers)
        with torch.no_grad():
            flat = self.convs(torch.zeros(1, 3, h, w)).flatten(1).shape[1]
        widths = [flat] + list(m["fc"])
        self.adv = nn.ModuleList(
            [nn.Linear(widths[i], widths[i + 1]) for i in range(4)] + [nn.Linear(widths[4], actions)])
        self.val = nn.ModuleList(
            [nn.Linear(widths[i], widths[i + 1]) for i in range(4)] + [nn.Linear(widths[4], 1)])
        self.input = (h, w)
        self.actions = actions

    def trunk(self, x, cut):
        f = self.convs(x).flatten(1)
        a, v = f, f
        for l in range(cut):
            a, v = torch.relu(self.adv[l](a)), torch.relu(self.val[l](v))
        return a, v

    def head(self, a, v, cut):
        for l in range(cut, FC_LEVELS):
            a, v = self.adv[l](a), self.val[l](v)
            if l + 1 < FC_LEVELS:
                a, v = torch.relu(a), torch.relu(v)
        return v + a - a.mean(1, keepdim=True)

    def forward(self, x):
        return self.head(*self.trunk(x, 0), 0)

    def freeze(self, cut):
        for p in self.convs.parameters():
            p.requires_grad_(False)
        for l in range(cut):
            for p in list(self.adv[l].parameters()) + list(self.val[l].parameters()):
                p.requires_grad_(False)


def standardize(u8):
    x = u8.float() / 255.0
    n = x[0].numel()
    mean = x.mean((1, 2, 3), keepdim=True)
    std = x.std((1, 2, 3), keepdim=True, unbiased=False).clamp_min(1.0 / n ** 0.5)
    return (x - mean) / std


def step_fn(cfg, net, target, opt, batch, cut, cached):
    rl = cfg["rl"]
    s, s2, act, r, nd, w = batch
    with torch.no_grad():
        if cached:
            q2, qt = net.head(*s2, cut), target.head(*s2, cut)
        else:
            x2 = standardize(s2)
            q2, qt = net(x2), target(x2)
        y = r + rl["gamma"] * nd * qt.gather(1, q2.argmax(1, keepdim=True)).squeeze(1)
    q = net.head(*s, cut) if cached else net(standardize(s))
    td = q.gather(1, act[:, None]).squeeze(1) - y
    if rl["td_clip"] > 0:
        td = td.clamp(-rl["td_clip"], rl["td_clip"])
    d = rl["huber_delta"]
    absd = td.abs()
    quad = absd.clamp(max=d)
    huber = 0.5 * quad ** 2 + d * (absd - quad)
    loss = (huber * w).mean() if rl["reduction"] == "mean" else (huber * w).sum()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.item()


def setup(cfg, cut, cached, n):
    net = AlexNetDuel(cfg)
    h, w = net.input
    if cut is not None:
        net.freeze(cut)
    target = AlexNetDuel(cfg)
    target.load_state_dict(net.state_dict())
    params = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cfg["rl"]["lr"],
                           betas=(cfg["rl"]["adam_beta1"], cfg["rl"]["adam_beta2"]))
    frames = lambda: torch.randint(0, 256, (n, 3, h, w), dtype=torch.uint8)
    if cached:
        with torch.no_grad():
            s, s2 = net.trunk(standardize(frames()), cut), net.trunk(standardize(frames()), cut)
    else:
        s, s2 = frames(), frames()
    batch = (s, s2, torch.arange(n) % net.actions, torch.arange(n) * 0.1,
             (torch.arange(n) % 3 != 0).float(), torch.ones(n))
    return net, target, opt, batch


def torch_ms(cfg, cut, cached, n, steps):
    """Mean ms of one training step after three warm-up steps."""
    net, target, opt, batch = setup(cfg, cut, cached, n)
    for _ in range(3):
        step_fn(cfg, net, target, opt, batch, cut or 0, cached)
    t = time.perf_counter()
    for _ in range(steps):
        step_fn(cfg, net, target, opt, batch, cut or 0, cached)
    return (time.perf_counter() - t) * 1e3 / steps


def navrl_ms(binary, preset):
    """navrl's e2e and cached last2 step, from `examples/step_cost` (built with --release)."""
    out = subprocess.run([binary, preset], capture_output=True, text=True, check=True).stdout
    rows = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[1] == "train_step":
            rows[parts[0]] = float(parts[3])
    return rows["e2e"], rows["last2"]


def torch_act_ms(cfg, n=20):
    """Median ms of one frame's forward (standardised, inference mode) over five rounds."""
    net = AlexNetDuel(cfg).eval()
    h, w = net.input
    frame = torch.randint(0, 256, (1, 3, h, w), dtype=torch.uint8)
    times = []
    with torch.inference_mode():
        for _ in range(3):
            net(standardize(frame))
        for _ in range(5):
            t = time.perf_counter()
            for _ in range(n):
                net(standardize(frame))
            times.append((time.perf_counter() - t) * 1e3 / n)
    return median(times)


def navrl_act_ms(binary, preset, threads):
    """navrl's batch-1 forward from `examples/act_cost` (built with --release)."""
    cores = ",".join(str(c) for c in range(threads))
    out = subprocess.run(["taskset", "-c", cores, binary, preset, "5", "--threads", str(threads)],
                         capture_output=True, text=True, check=True).stdout
    return float(out.rsplit(":", 1)[1].split()[0])


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("preset")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--navrl", metavar="STEP_COST",
                    help="also time navrl (target/release/examples/step_cost), interleaved "
                         "round by round with PyTorch, and print the ratios")
    ap.add_argument("--act", metavar="ACT_COST",
                    help="time the batch-1 forward against navrl's examples/act_cost instead")
    ap.add_argument("--threads", type=int, default=1, help="with --act: threads and cores")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    with open(args.preset, "rb") as f:
        cfg = tomllib.load(f)
    torch.manual_seed(1)
    n = args.batch
    if args.act:
        os.sched_setaffinity(0, set(range(args.threads)))
        torch.set_num_threads(args.threads)
    print(f"PyTorch {torch.__version__}, {torch.get_num_threads()} threads, {args.preset}, batch {n}")
    if args.act:
        preset = os.path.splitext(os.path.basename(args.preset))[0]
        ours, theirs = [], []
        for r in range(args.rounds):
            ours.append(navrl_act_ms(args.act, preset, args.threads))
            theirs.append(torch_act_ms(cfg))
            print(f"round {r + 1}: navrl {ours[-1]:.2f} / PyTorch {theirs[-1]:.2f} ms")
        ratios = [a / b for a, b in zip(ours, theirs)]
        print("| forward | threads | navrl (ms, median) | PyTorch (ms, median) | navrl / PyTorch |")
        print("|---|---:|---:|---:|---:|")
        print(f"| {preset} batch 1 | {args.threads} | {median(ours):.2f} | {median(theirs):.2f} "
              f"| {median(ratios):.2f}x |")
        return
    if args.navrl:
        # This machine is noisy: alternate the two, and compare medians of the rounds.
        preset = os.path.splitext(os.path.basename(args.preset))[0]
        rows = {"e2e/full": ([], []), "last2/cached": ([], [])}
        for r in range(args.rounds):
            e2e, last2 = navrl_ms(args.navrl, preset)
            rows["e2e/full"][0].append(e2e)
            rows["last2/cached"][0].append(last2)
            rows["e2e/full"][1].append(torch_ms(cfg, None, False, n, args.steps))
            rows["last2/cached"][1].append(torch_ms(cfg, 3, True, n, args.steps))
            print(f"round {r + 1}: " + ", ".join(
                f"{k} navrl {v[0][-1]:.2f} / PyTorch {v[1][-1]:.2f} ms" for k, v in rows.items()))
        print("| step | navrl (ms, median) | PyTorch (ms, median) | navrl / PyTorch |")
        print("|---|---:|---:|---:|")
        for k, (ours, theirs) in rows.items():
            ratios = [a / b for a, b in zip(ours, theirs)]
            print(f"| {k} | {median(ours):.2f} | {median(theirs):.2f} | {median(ratios):.2f}x |")
        return
    for name, cut, cached in [("e2e", None, False), ("last4", 1, False),
                              ("last2", 3, False), ("last2", 3, True)]:
        ms = torch_ms(cfg, cut, cached, n, args.steps)
        path = "cached" if cached else "full"
        print(f"train_step {name}/{path}: {ms:.2f} ms")


if __name__ == "__main__":
    main()
