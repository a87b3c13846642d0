"""The same seed gives the same episodes, and Python gives what navrl's Rust API gives
(examples/sim_trace.rs drives `SimEnv` directly)."""

import json
import subprocess
import threading

import numpy as np

import navrl

TINY = dict(preset="tiny", config={"camera.renderer": "cpu"})


def checksum(a: np.ndarray) -> int:
    """Sum of value_j * (j + 1), wrapping in uint64 (the example's checksum)."""
    flat = a.reshape(-1)
    if flat.dtype == np.float32:
        flat = flat.view(np.uint32)
    idx = np.arange(1, flat.size + 1, dtype=np.uint64)
    return int((flat.astype(np.uint64) * idx).sum(dtype=np.uint64))


def fixed_actions(t, n, actions):
    return np.array([(7 * t + 3 * i) % actions for i in range(n)])


def drive(envs, steps):
    """Observations, rewards and ends of a fixed action sequence."""
    out = []
    obs, _ = envs.reset(seed=11)
    out.append((obs["rgb"].copy(), obs["depth"].copy()))
    for t in range(steps):
        obs, r, term, trunc, info = envs.step(fixed_actions(t, envs.num_envs, envs.single_action_space.n))
        out.append((obs["rgb"].copy(), obs["depth"].copy(), r.copy(), term.copy(), trunc.copy(),
                    list(info["crash"])))
    return out


def same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for p, q in zip(x, y):
            if isinstance(p, np.ndarray):
                assert np.array_equal(p, q)
            else:
                assert p == q


def test_the_same_seed_gives_the_same_episodes():
    a = drive(navrl.VectorEnv(env="condo", num_envs=4, **TINY), 60)
    b = drive(navrl.VectorEnv(env="condo", num_envs=4, **TINY), 60)
    same(a, b)
    c = navrl.VectorEnv(env="condo", num_envs=4, **TINY)
    obs, _ = c.reset(seed=12)
    assert not np.array_equal(obs["rgb"], a[0][0]), "another seed, the same starts"


def test_python_gives_what_the_rust_api_gives(sim_trace_bin):
    drones, steps = 4, 80
    trace = subprocess.run(
        [sim_trace_bin, "condo", "tiny", str(drones), str(steps), "camera.renderer=cpu", "seed=5"],
        check=True, capture_output=True, text=True,
    ).stdout.splitlines()
    rust = [json.loads(line) for line in trace]
    envs = navrl.VectorEnv(env="condo", num_envs=drones, autoreset="same_step", **TINY)
    obs, _ = envs.reset(seed=5)
    assert [str(checksum(o)) for o in obs["rgb"]] == rust[0]["rgb"]
    assert [str(checksum(o)) for o in obs["depth"]] == rust[0]["depth"]
    ended = 0
    for t in range(steps):
        obs, reward, terminated, truncated, info = envs.step(fixed_actions(t, drones, envs.single_action_space.n))
        row = rust[t + 1]
        assert [str(checksum(o)) for o in obs["rgb"]] == row["rgb"], f"step {t}"
        assert [str(checksum(o)) for o in obs["depth"]] == row["depth"], f"step {t}"
        assert reward.tolist() == [float(np.float32(r)) for r in row["reward"]], f"step {t}"
        assert terminated.tolist() == row["done"] and not truncated.any()
        assert list(info["crash"]) == row["crash"]
        assert np.allclose(info["distance_m"], np.float32(row["distance_m"]), rtol=0, atol=0)
        for i, final in enumerate(row["final"]):
            if final is None:
                assert "final_obs" not in info or not info["_final_obs"][i]
            else:
                ended += 1
                view = info["final_obs"][i]
                assert [str(checksum(view["rgb"])), str(checksum(view["depth"]))] == final
    assert ended > 0, "no episode ended: the comparison never saw a reset"


def test_two_envs_stepped_from_two_threads_give_their_own_episodes():
    alone = [drive(navrl.VectorEnv(env=e, num_envs=2, **TINY), 40) for e in ("condo", "twisty")]
    together = [None, None]

    def run(k, name):
        together[k] = drive(navrl.VectorEnv(env=name, num_envs=2, **TINY), 40)

    threads = [threading.Thread(target=run, args=(k, e)) for k, e in enumerate(("condo", "twisty"))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(alone, together):
        same(a, b)
    # One env shared by two threads: each call is whole (the drones step under a lock).
    envs = navrl.VectorEnv(env="condo", num_envs=2, seed=1, **TINY)
    envs.reset()
    errors = []

    def hammer():
        try:
            for _ in range(30):
                obs, *_ = envs.step(np.zeros(2, dtype=np.int64))
                assert obs in envs.observation_space
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=hammer) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
