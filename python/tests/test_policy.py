"""navrl.Policy: navrl's own forward pass from Python, the CLI's MSF when flown from here,
and the weights in PyTorch's layout (navrl.torch where torch is installed)."""

import re
import subprocess

import numpy as np
import pytest

import navrl
from conftest import TINY


def test_q_values_are_navrls(tiny_run, navrl_bin, tmp_path):
    subprocess.run([navrl_bin, "export", "--onnx", tmp_path / "p.onnx", "--run", tiny_run, "--fixture", "16"],
                   check=True, capture_output=True)
    policy = navrl.Policy.load(str(tiny_run))
    h, w = policy.input_shape
    frames = np.fromfile(tmp_path / "p.frames.u8", dtype=np.uint8).reshape(16, h, w, 3)
    expect = np.fromfile(tmp_path / "p.q.f32", dtype="<f4").reshape(16, policy.num_actions)
    q = policy.q_values(frames)
    assert q.dtype == np.float32 and q.shape == expect.shape
    np.testing.assert_allclose(q, expect, rtol=1e-5, atol=1e-6)
    assert np.array_equal(policy.act(frames), q.argmax(axis=1))
    np.testing.assert_allclose(policy.q_values(frames[3]), expect[3:4], rtol=1e-5, atol=1e-6)
    # A strided view (every other frame) is read as the frames it shows.
    np.testing.assert_allclose(policy.q_values(frames[::2]), expect[::2], rtol=1e-5, atol=1e-6)
    assert policy.header["preset"] == "tiny" and policy.header["actions"] == policy.num_actions


def test_bad_policy_input_raises(tiny_run, tmp_path):
    with pytest.raises(ValueError, match="cannot open checkpoint"):
        navrl.Policy.load(str(tmp_path / "missing.safetensors"))
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="junk.safetensors"):
        navrl.Policy.load(str(tmp_path / "junk.safetensors"))
    policy = navrl.Policy.load(str(tiny_run))
    with pytest.raises(ValueError, match="do not fit"):
        policy.q_values(np.zeros((2, 10, 10, 3), dtype=np.uint8))


def test_msf_flown_from_python_is_the_clis(tiny_run, navrl_bin):
    n = 4
    out = subprocess.run(
        [navrl_bin, "eval-msf", *TINY, "--run", tiny_run, "--env", "condo", "--starts", str(n)],
        check=True, capture_output=True, text=True,
    ).stdout
    row = next(line for line in out.splitlines() if line.startswith(f"| {tiny_run} |"))
    cli = [float(d) for d in row.strip("| \n").split("|")[-1].split()]
    envs = navrl.VectorEnv(env="condo", num_envs=n, preset="tiny", observation="rgb",
                           config={"camera.renderer": "cpu"})
    cap = float(re.search(r"max_distance_m = ([0-9.]+)", envs.config_toml()).group(1))
    policy = navrl.Policy.load(str(tiny_run))
    obs = envs.place(envs.msf_starts(n))
    flown = np.zeros(n)
    done = np.zeros(n, dtype=bool)
    for _ in range(10_000):
        if done.all():
            break
        obs, _, terminated, _, info = envs.step(policy.act(obs))
        for i in np.flatnonzero(~done):
            flown[i] = min(info["distance_m"][i], cap)
            done[i] = terminated[i] or info["distance_m"][i] >= cap
    assert done.all()
    assert [f"{d:.1f}" for d in flown] == [f"{d:.1f}" for d in cli]


def test_state_dict_is_in_pytorchs_layout(tiny_run):
    policy = navrl.Policy.load(str(tiny_run))
    sd = policy.state_dict()
    convs = policy.header["convs"]
    assert sd["convs.0.weight"].shape[:2] == (convs[0][0], 3)
    assert sd["adv.4.weight"].shape == (policy.num_actions, sd["adv.3.weight"].shape[0])
    assert sd["val.4.weight"].shape[0] == 1
    assert all(v.dtype == np.float32 for v in sd.values())


def test_the_torch_twin_gives_navrls_q_values(tiny_run, navrl_bin, tmp_path):
    torch = pytest.importorskip("torch", reason="torch is not installed: navrl.torch untested here")
    from navrl.torch import from_policy

    policy = navrl.Policy.load(str(tiny_run))
    net = from_policy(policy)
    h, w = policy.input_shape
    frames = np.random.default_rng(3).integers(0, 256, (8, h, w, 3), dtype=np.uint8)
    with torch.no_grad():
        q = net(torch.from_numpy(frames)).numpy()
    np.testing.assert_allclose(q, policy.q_values(frames), rtol=1e-4, atol=1e-5)
