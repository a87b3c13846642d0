#!/usr/bin/env bash
# A widely used client against the emulator: djitellopy (PyPI) flies `navrl fake-tello`.
# Installs djitellopy into target/python-venv (once; the venv tests/python.sh uses too), builds
# navrl as `cargo test` does, runs the check.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/python-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
# djitellopy 2.5.0 reads frames through av, numpy and pillow (av's `to_image`); it declares
# opencv-python too, which it never imports and which is 300 MB on a disk a clean build
# already fills, so those three are installed by name and djitellopy without its own list.
"$venv/bin/python" -c "import djitellopy, av, numpy, PIL" 2>/dev/null ||
  { "$venv/bin/pip" install -q "av==18.*" numpy pillow &&
    "$venv/bin/pip" install -q --no-deps "djitellopy==2.5.0"; }
# The binary `cargo test` builds (and links to target/debug/navrl again when fresh): a plain
# `cargo build` resolves the dependencies' features without the dev-dependencies and so
# compiles burn, wgpu and parry a second time.
cargo test --workspace --locked --quiet --no-run
timeout 180 "$venv/bin/python" tests/djitellopy_check.py target/debug/navrl
