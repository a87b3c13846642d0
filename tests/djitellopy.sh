#!/usr/bin/env bash
# A widely used client against the emulator: djitellopy (PyPI) flies `navrl fake-tello`.
# Installs djitellopy into target/djitellopy-venv (once), builds navrl as `cargo test` does,
# runs the check.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/djitellopy-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q "djitellopy==2.5.0"
fi
# The binary `cargo test` builds (and links to target/debug/navrl again when fresh): a plain
# `cargo build` resolves the dependencies' features without the dev-dependencies and so
# compiles burn, wgpu and parry a second time.
cargo test --workspace --locked --quiet --no-run
timeout 180 "$venv/bin/python" tests/djitellopy_check.py target/debug/navrl
