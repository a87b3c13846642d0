"""navrl's AlexNetDuel as a ``torch.nn.Module`` (only where PyTorch is installed): the same
forward pass as navrl's, from uint8 frames ``[N, H, W, 3]`` to Q-values ``[N, actions]``, with
a navrl checkpoint's weights, so a user can go on in PyTorch.

    from navrl.torch import load
    net = load("runs/x/policy.safetensors")
    q = net(torch.from_numpy(obs["rgb"]))
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from . import _navrl

FC_LEVELS = 5


class AlexNetDuel(nn.Module):
    """Five convolutions (ReLU, max-pool 3/2 where the layer table pools), then two streams
    of five fully connected layers (advantage and value) joined as V + A - mean(A); the input
    standardised per image as navrl (and TensorFlow's ``per_image_standardization``) does."""

    def __init__(self, header: dict, shapes: dict[str, tuple[int, ...]]):
        super().__init__()
        self.input_shape = tuple(header["input"])
        self.pools = [bool(c[4]) for c in header["convs"]]
        channels = 3
        self.convs = nn.ModuleList()
        for out, kernel, stride, pad, _pool in header["convs"]:
            self.convs.append(nn.Conv2d(channels, out, kernel, stride, pad))
            channels = out
        self.adv = nn.ModuleList(
            nn.Linear(shapes[f"adv.{l}.weight"][1], shapes[f"adv.{l}.weight"][0]) for l in range(FC_LEVELS)
        )
        self.val = nn.ModuleList(
            nn.Linear(shapes[f"val.{l}.weight"][1], shapes[f"val.{l}.weight"][0]) for l in range(FC_LEVELS)
        )

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        if frames.dim() == 3:
            frames = frames.unsqueeze(0)
        x = frames.to(torch.float32) / 255.0
        n = x[0].numel()
        mean = x.mean(dim=(1, 2, 3), keepdim=True)
        std = ((x - mean) ** 2).mean(dim=(1, 2, 3), keepdim=True).sqrt().clamp_min(n ** -0.5)
        x = ((x - mean) / std).permute(0, 3, 1, 2)
        for conv, pool in zip(self.convs, self.pools):
            x = F.relu(conv(x))
            if pool:
                x = F.max_pool2d(x, 3, 2)
        a = v = x.flatten(1)
        for l in range(FC_LEVELS):
            a, v = self.adv[l](a), self.val[l](v)
            if l + 1 < FC_LEVELS:
                a, v = F.relu(a), F.relu(v)
        return v + a - a.mean(dim=1, keepdim=True)


def from_policy(policy: _navrl.Policy) -> AlexNetDuel:
    """The PyTorch twin of a loaded ``navrl.Policy``, with its weights."""
    state = policy.state_dict()
    net = AlexNetDuel(policy.header, {k: v.shape for k, v in state.items()})
    net.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in state.items()})
    return net.eval()


def load(path: str) -> AlexNetDuel:
    """A navrl checkpoint (or run folder) as a PyTorch module."""
    return from_policy(_navrl.Policy.load(str(path)))
