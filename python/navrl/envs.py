"""Gymnasium's interfaces over navrl's simulator: ``VectorEnv`` (N drones stepped and rendered
together) and ``Env`` (one drone), both on ``navrl._navrl.Sim``."""

from __future__ import annotations

from typing import Any, Iterable, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _navrl

OBSERVATIONS = ("rgb", "depth")


def _overrides(seed: int | None, actions: str | None, config: Mapping[str, Any] | None) -> list[str]:
    """navrl's ``--set key=value`` strings for the keyword arguments."""
    out = []
    if seed is not None:
        out.append(f"seed={int(seed)}")
    if actions is not None:
        if actions == "tello":
            out.append("actions.kind=tello")
        else:
            out.append("actions.kind=perception")
            out.append(f"actions.variant={actions}")
    for key, value in (config or {}).items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, str):
            text = value
        elif isinstance(value, (list, tuple)):
            text = "[" + ", ".join(repr(v) if not isinstance(v, str) else f'"{v}"' for v in value) + "]"
        else:
            text = repr(value)
        out.append(f"{key}={text}")
    return out


def _observation_kinds(observation: str | Iterable[str]) -> tuple[str, ...]:
    kinds = (observation,) if isinstance(observation, str) else tuple(observation)
    bad = [k for k in kinds if k not in OBSERVATIONS]
    if bad or not kinds or "rgb" not in kinds:
        raise ValueError(
            f"observation {observation!r}: choose 'rgb' or ('rgb', 'depth') (got {bad or kinds})"
        )
    return kinds


def _single_space(sim: _navrl.Sim, kinds: tuple[str, ...]) -> spaces.Space:
    h, w = sim.height, sim.width
    rgb = spaces.Box(0, 255, (h, w, 3), np.uint8)
    if kinds == ("rgb",):
        return rgb
    return spaces.Dict(
        {"rgb": rgb, "depth": spaces.Box(0.0, sim.far_m, (h, w), np.float32)}
    )


class VectorEnv(gym.vector.VectorEnv):
    """``num_envs`` drones in one navrl environment, stepped and rendered together.

    Args:
        env: a library environment (``navrl.environments()`` lists them), e.g. ``"condo"``.
        num_envs: drones flying at once.
        preset: navrl's config preset (``"tiny"``, ``"cpu"``, ``"paper"``, ``"tello"``) or a
            path to a config file.
        seed: fixes the starts, the action noise, the textures and the sensor.
        actions: ``"normal"``, ``"dilated"``, ``"rotated"`` (the paper's perception grid) or
            ``"tello"`` (forward, cw, ccw); None keeps the preset's.
        observation: ``"rgb"`` or ``("rgb", "depth")`` (planar depth in metres, up to the
            camera's far plane ``camera.far_m``).
        config: any other config keys, as with ``--set`` (``{"camera.width": 64}``).
        autoreset: ``"next_step"`` (Gymnasium's default) or ``"same_step"``.
        max_episode_steps: truncates longer episodes (None: episodes end at a crash only).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        env: str = "condo",
        num_envs: int = 1,
        preset: str = "cpu",
        seed: int | None = None,
        actions: str | None = None,
        observation: str | Iterable[str] = ("rgb", "depth"),
        config: Mapping[str, Any] | None = None,
        autoreset: str = "next_step",
        max_episode_steps: int | None = None,
    ):
        self._kinds = _observation_kinds(observation)
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        if autoreset not in modes:
            raise ValueError(f"autoreset {autoreset!r} is not one of {sorted(modes)}")
        self._sim = _navrl.Sim(
            env,
            int(num_envs),
            preset,
            _overrides(seed, actions, config),
            "depth" in self._kinds,
            autoreset,
            max_episode_steps,
        )
        self.metadata = {**VectorEnv.metadata, "autoreset_mode": modes[autoreset]}
        self.num_envs = self._sim.num_envs
        self.single_observation_space = _single_space(self._sim, self._kinds)
        self.single_action_space = spaces.Discrete(self._sim.num_actions)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.spec = None

    @property
    def renderer(self) -> str:
        """Which of navrl's renderers draws the views (and why it was chosen)."""
        return self._sim.renderer

    @property
    def env_name(self) -> str:
        return self._sim.env_name

    def config_toml(self) -> str:
        """The whole config the drones run under, as navrl writes it."""
        return self._sim.config_toml()

    def msf_starts(self, n: int) -> np.ndarray:
        """The ``n`` start poses ``navrl eval-msf`` flies from here under this config:
        ``[n, 4]`` float32 rows of x, y, z (metres) and yaw (radians)."""
        return self._sim.msf_starts(int(n))

    def place(self, poses):
        """Puts drone i at ``poses[i]`` (``[x, y, z, yaw]``) and starts its episode there;
        returns the observations, as ``reset`` does."""
        poses = np.asarray(poses, dtype=np.float32)
        if poses.shape != (self.num_envs, 4):
            raise ValueError(f"poses of shape {poses.shape}: give [{self.num_envs}, 4] (x, y, z, yaw)")
        rgb, depth = self._sim.place(poses.tolist())
        return self._obs(rgb, depth)

    def _obs(self, rgb, depth):
        return rgb if self._kinds == ("rgb",) else {"rgb": rgb, "depth": depth}

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            # One seed for the whole batch: navrl draws each drone's stream from it.
            seed = seed[0] if seed else None
        super().reset(seed=seed)
        rgb, depth = self._sim.reset(None if seed is None else int(seed))
        return self._obs(rgb, depth), {}

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(
                f"actions of shape {actions.shape} for {self.num_envs} drones: give one int per drone"
            )
        if not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"actions must be integers (got dtype {actions.dtype})")
        rgb, depth, reward, terminated, truncated, raw = self._sim.step(actions.tolist())
        info = {
            "crash": np.array(raw["crash"]),
            "distance_m": raw["distance_m"],
            "pose": raw["pose"],
        }
        if "final_obs" in raw:
            finals = np.full(self.num_envs, None, dtype=object)
            for i, view in enumerate(raw["final_obs"]):
                if view is not None:
                    r, d = view
                    finals[i] = self._obs(r[0], None if d is None else d[0])
            info["final_obs"] = finals
            info["_final_obs"] = np.array([f is not None for f in finals])
        return self._obs(rgb, depth), reward, terminated, truncated, info


class Env(gym.Env):
    """One drone in a navrl environment (the arguments are ``VectorEnv``'s).

    Episodes end at a crash (terminated) or, with ``max_episode_steps``, at the time limit
    (truncated); call ``reset()`` after either, as Gymnasium asks.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        env: str = "condo",
        preset: str = "cpu",
        actions: str | None = None,
        observation: str | Iterable[str] = ("rgb", "depth"),
        config: Mapping[str, Any] | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: navrl renders 'rgb_array' only")
        self.render_mode = render_mode
        self._kinds = _observation_kinds(observation)
        self._make = dict(
            env=env, preset=preset, actions=actions, config=config, max_episode_steps=max_episode_steps
        )
        # Next-step autoreset: the step that ends an episode returns its last view, and
        # reset() then starts the episode navrl already drew for the crashed drone.
        self._vec = VectorEnv(num_envs=1, observation=self._kinds, **self._make)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self._last = None

    def _one(self, obs):
        if isinstance(obs, dict):
            return {k: v[0] for k, v in obs.items()}
        return obs[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and not getattr(self, "_seeded", False):
            # Gymnasium's own generator seeds navrl on the first reset without a seed.
            seed = int(self.np_random.integers(0, 2**63 - 1))
        self._seeded = True
        obs, _ = self._vec.reset(seed=seed)
        self._last = self._one(obs)
        return self._last, {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        obs, reward, terminated, truncated, info = self._vec.step(np.array([int(action)]))
        one = {
            "crash": str(info["crash"][0]),
            "distance_m": float(info["distance_m"][0]),
            "pose": info["pose"][0],
        }
        self._last = self._one(obs)
        return self._last, float(reward[0]), bool(terminated[0]), bool(truncated[0]), one

    def render(self):
        if self.render_mode == "rgb_array" and self._last is not None:
            return self._last["rgb"] if isinstance(self._last, dict) else self._last
        return None


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def register_envs() -> None:
    """Registers ``navrl/<Name>-v0`` (``navrl/Condo-v0``, ``navrl/ComplexIndoor-v0``, ...) for
    every built-in environment, each taking ``Env``'s arguments."""
    for name, _role, _description in _navrl.environments():
        env_id = f"navrl/{_camel(name)}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="navrl.envs:Env", kwargs={"env": name})
