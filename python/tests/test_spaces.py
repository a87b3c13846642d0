"""The space and dtype contract of navrl.VectorEnv and navrl.Env, zero-copy observations,
and errors raised with navrl's message."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import navrl

TINY = dict(preset="tiny", config={"camera.renderer": "cpu"})


def test_vector_spaces_and_dtypes():
    envs = navrl.VectorEnv(env="condo", num_envs=4, seed=1, **TINY)
    single = envs.single_observation_space
    assert isinstance(single, spaces.Dict) and set(single.spaces) == {"rgb", "depth"}
    h, w = single["rgb"].shape[:2]
    assert single["rgb"] == spaces.Box(0, 255, (h, w, 3), np.uint8)
    assert single["depth"] == spaces.Box(0.0, 100.0, (h, w), np.float32)  # tiny's camera.far_m
    assert envs.single_action_space == spaces.Discrete(envs.single_action_space.n)
    assert envs.action_space == spaces.MultiDiscrete([envs.single_action_space.n] * 4)
    assert envs.observation_space["rgb"].shape == (4, h, w, 3)
    obs, info = envs.reset(seed=3)
    assert obs in envs.observation_space and info == {}
    assert obs["rgb"].dtype == np.uint8 and obs["depth"].dtype == np.float32
    assert (obs["depth"] > 0).all() and np.isfinite(obs["depth"]).all()
    for _ in range(20):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert obs in envs.observation_space
        assert reward.dtype == np.float32 and reward.shape == (4,)
        assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
        assert info["pose"].shape == (4, 4) and info["distance_m"].shape == (4,)
        assert all(c in ("", "too_close", "contact", "out_of_bounds", "stuck") for c in info["crash"])
        assert ((info["crash"] != "") == terminated).all()


def test_rgb_only_observation_and_the_tello_actions():
    envs = navrl.VectorEnv(env="twisty", num_envs=2, seed=1, actions="tello", observation="rgb", **TINY)
    assert isinstance(envs.single_observation_space, spaces.Box)
    assert envs.single_action_space == spaces.Discrete(3)
    obs, _ = envs.reset()
    assert obs.shape == (2, *envs.single_observation_space.shape)


def test_observations_reach_numpy_without_a_copy():
    envs = navrl.VectorEnv(env="condo", num_envs=3, seed=1, **TINY)
    obs, _ = envs.reset(seed=1)
    for o in (obs, envs.step(np.zeros(3, dtype=np.int64))[0]):
        for a in (o["rgb"], o["depth"]):
            # The array's memory is the batch navrl gathered, held by its base object.
            assert not a.flags.owndata and a.base is not None
            assert type(a.base).__name__ == "PySliceContainer"
            assert a.flags.c_contiguous and a.flags.writeable


def test_every_config_key_is_settable_and_reported():
    envs = navrl.VectorEnv(env="condo", num_envs=1, preset="tiny",
                           config={"camera.renderer": "cpu", "camera.width": 48, "camera.height": 40})
    assert envs.single_observation_space["rgb"].shape == (40, 48, 3)
    assert "width = 48" in envs.config_toml()
    # condo is boxes: camera.renderer = "cpu" draws them with the column renderer, and says it
    # was told to (where "auto" chose it, the reason names the adapter).
    assert envs.renderer == 'cpu column renderer (camera.renderer = "cpu")', envs.renderer


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(env="nowhere"), "no environment named"),
        (dict(config={"camera.widht": 3}), "widht"),
        (dict(preset="no/such/preset.toml"), "cannot read config"),
        (dict(actions="sideways"), "sideways"),
        (dict(observation="lidar"), "lidar"),
        (dict(autoreset="sometimes"), "sometimes"),
        (dict(num_envs=0), "num_envs"),
    ],
)
def test_bad_arguments_raise_with_navrls_message(kwargs, needle):
    args = dict(env="condo", num_envs=1, **TINY)
    args.update(kwargs)
    with pytest.raises(ValueError, match=needle):
        navrl.VectorEnv(**args)


def test_bad_actions_raise():
    envs = navrl.VectorEnv(env="condo", num_envs=2, seed=1, **TINY)
    envs.reset()
    n = envs.single_action_space.n
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match="out of range"):
        envs.step(np.array([0, n]))
    with pytest.raises(ValueError, match="out of range"):
        envs.step(np.array([-1, 0]))
    with pytest.raises(ValueError, match="integers"):
        envs.step(np.array([0.5, 1.0]))
    env = navrl.Env(env="condo", **TINY)
    env.reset(seed=1)
    with pytest.raises(ValueError, match="not in"):
        env.step(n)


def test_every_library_environment_is_registered():
    names = [name for name, _role, _ in navrl.environments()]
    assert "condo" in names and "complex_indoor" in names
    for name in names:
        assert f"navrl/{''.join(p.capitalize() for p in name.split('_'))}-v0" in gym.registry
    env = gym.make("navrl/ComplexIndoor-v0", **TINY)
    obs, _ = env.reset(seed=2)
    assert obs in env.observation_space
