"""Shared fixtures: navrl's binaries from the same build as the native module (`cargo test
--workspace` puts both under target/debug), and a tiny trained run."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _binary(env: str, rel: str) -> pathlib.Path:
    path = pathlib.Path(os.environ.get(env, ROOT / rel))
    if not path.exists():
        pytest.fail(f"{path} is missing: build it with `cargo test --workspace --no-run` (or set {env})")
    return path


@pytest.fixture(scope="session")
def navrl_bin() -> pathlib.Path:
    return _binary("NAVRL_BIN", "target/debug/navrl")


@pytest.fixture(scope="session")
def sim_trace_bin() -> pathlib.Path:
    return _binary("NAVRL_SIM_TRACE", "target/debug/examples/sim_trace")


TINY = ["-c", "tiny", "--set", "camera.renderer=cpu"]


@pytest.fixture(scope="session")
def tiny_run(navrl_bin, tmp_path_factory) -> pathlib.Path:
    """A tiny meta-trained run (a few hundred steps: weights that are not the initial ones)."""
    out = tmp_path_factory.mktemp("runs") / "meta"
    subprocess.run(
        [navrl_bin, "train-meta", *TINY, "--set", "meta.steps=300", "--set", "meta.checkpoint_every=100",
         "--set", "log.tensorboard=false", "--out", out],
        check=True, capture_output=True, text=True,
    )
    return out
