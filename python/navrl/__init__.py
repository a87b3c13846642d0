"""navrl from Python: the indoor drone simulator as Gymnasium environments, and navrl's
policies.

    import gymnasium as gym, navrl
    envs = navrl.VectorEnv(env="condo", num_envs=16, preset="cpu", seed=1)
    env = gym.make("navrl/Condo-v0")
    policy = navrl.Policy.load("runs/x/policy.safetensors")

The simulator, the renderers and the network are navrl's own (Rust, in the native module
``navrl._navrl``); this package adds Gymnasium's interfaces over them.
"""

from ._navrl import Policy, __version__, environments
from .envs import Env, VectorEnv, register_envs

__all__ = ["Env", "VectorEnv", "Policy", "environments", "register_envs", "__version__"]

register_envs()
