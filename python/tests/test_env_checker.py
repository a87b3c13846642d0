"""navrl.Env passes Gymnasium's own environment checker with no warnings."""

import warnings

import gymnasium as gym
from gymnasium.utils.env_checker import check_env

import navrl


def test_check_env_passes_without_warnings():
    for observation in (("rgb", "depth"), "rgb"):
        # Through gym.make: the checker re-makes it from its spec to try the render modes.
        env = gym.make("navrl/Condo-v0", preset="tiny", observation=observation,
                       config={"camera.renderer": "cpu"}).unwrapped
        assert isinstance(env, navrl.Env)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env)


def test_check_env_passes_through_gym_make_with_a_time_limit():
    env = gym.make("navrl/Condo-v0", preset="tiny", config={"camera.renderer": "cpu"},
                   max_episode_steps=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.reset(seed=4)
    for _ in range(5):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated:
            break
    assert terminated or truncated
