"""Gymnasium's autoreset rules: next-step (the default) and same-step, and the time limit."""

import numpy as np

import navrl

TINY = dict(preset="tiny", config={"camera.renderer": "cpu"})


def actions(t, n, k):
    return np.array([(5 * t + 2 * i) % k for i in range(n)])


def test_next_step_returns_the_last_view_then_the_new_episode_with_zero_reward():
    n = 4
    nxt = navrl.VectorEnv(env="condo", num_envs=n, **TINY)
    same = navrl.VectorEnv(env="condo", num_envs=n, autoreset="same_step", **TINY)
    assert nxt.metadata["autoreset_mode"].value == "NextStep"
    assert same.metadata["autoreset_mode"].value == "SameStep"
    k = nxt.single_action_space.n
    o_n, _ = nxt.reset(seed=8)
    o_s, _ = same.reset(seed=8)
    for t in range(300):
        a = actions(t, n, k)
        o_n, r_n, term_n, _, _ = nxt.step(a)
        o_s, r_s, term_s, _, info_s = same.step(a)
        assert np.array_equal(term_n, term_s) and np.array_equal(r_n, r_s)
        if term_n.any():
            break
    else:
        raise AssertionError("no drone crashed in 300 steps")
    ended = np.flatnonzero(term_n)
    for i in ended:
        # The ending step: next-step shows the last view, same-step the new episode's first
        # and the last view in info["final_obs"].
        assert info_s["_final_obs"][i]
        assert np.array_equal(o_n["rgb"][i], info_s["final_obs"][i]["rgb"])
        assert np.array_equal(o_n["depth"][i], info_s["final_obs"][i]["depth"])
        assert not np.array_equal(o_n["rgb"][i], o_s["rgb"][i])
    first = {i: o_s["rgb"][i].copy() for i in ended}
    a = actions(t + 1, n, k)
    o_n, r_n, term_n, trunc_n, _ = nxt.step(a)
    o_s, r_s, _, _, _ = same.step(a)
    for i in ended:
        # The next step ignores the action: the new episode's first view, reward 0.
        assert r_n[i] == 0.0 and not term_n[i] and not trunc_n[i]
        assert np.array_equal(o_n["rgb"][i], first[i])
    for j in set(range(n)) - set(ended):
        # The others step as ever (a drone ending now shows its last view in next-step only).
        assert r_n[j] == r_s[j]
        if not term_n[j]:
            assert np.array_equal(o_n["rgb"][j], o_s["rgb"][j])


def test_a_time_limit_truncates_and_restarts():
    envs = navrl.VectorEnv(env="condo", num_envs=3, max_episode_steps=4, **TINY)
    envs.reset(seed=2)
    seen_truncation = False
    for t in range(12):
        _, r, term, trunc, info = envs.step(np.zeros(3, dtype=np.int64))
        assert not (term & trunc).any()
        if trunc.any():
            seen_truncation = True
            i = np.flatnonzero(trunc)[0]
            _, r2, _, _, info2 = envs.step(np.zeros(3, dtype=np.int64))
            assert r2[i] == 0.0 and info2["distance_m"][i] == 0.0
            break
    assert seen_truncation
