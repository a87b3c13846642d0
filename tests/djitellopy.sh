#!/usr/bin/env bash
# A widely used client against the emulator: djitellopy (PyPI) flies `navrl fake-tello`.
# Installs djitellopy into target/djitellopy-venv (once), builds navrl, runs the check.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/djitellopy-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q "djitellopy==2.5.0"
fi
cargo build --locked --quiet
timeout 180 "$venv/bin/python" tests/djitellopy_check.py target/debug/navrl
