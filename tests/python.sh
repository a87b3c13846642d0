#!/usr/bin/env bash
# navrl from Python: the package in python/ (pytest: Gymnasium's contract, determinism against
# the Rust API, policies), then navrl's files in the Python tools people read them with:
# TensorBoard's EventAccumulator on a training run's event file (killed and resumed once),
# onnx's checker and onnxruntime on the exported tiny, cpu and lastK policies. Installs
# tensorboard, onnx, onnxruntime, numpy, gymnasium and pytest from PyPI into
# target/python-venv (once) and takes what `cargo test --workspace` built: the binary, the
# sim_trace example and the native module (no second compile). No torch: PyPI's is the CUDA
# build, which imports only beside its nvidia-* wheels (3 GB to fetch, 5.6 GB installed), so
# navrl.torch's test skips here; pytest's -rs lists every skip with its reason.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/python-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -c "import tensorboard, onnx, onnxruntime, gymnasium, pytest" 2>/dev/null ||
  "$venv/bin/pip" install -q "tensorboard==2.21.*" "onnx==1.24.*" "onnxruntime==1.31.*" numpy \
    "gymnasium==1.*" "pytest==8.*"
cargo test --workspace --locked --quiet --no-run
# The native module as `pip install ./python` would place it, from the build above (a
# `maturin develop` build beside it would be imported first: it goes).
rm -f python/navrl/_navrl.cpython-*.so python/navrl/_navrl.abi3.so
ln -sf ../../target/debug/deps/lib_navrl.so python/navrl/_navrl.so
PYTHONPATH=python "$venv/bin/python" -m pytest -q -rs -p no:cacheprovider python/tests
navrl=target/debug/navrl
work=$(mktemp -d)
pid=
log="$work/navrl.log"
trap 'rc=$?; [ -n "$pid" ] && kill -9 "$pid" 2>/dev/null; [ $rc -ne 0 ] && tail -n 30 "$log" >&2; rm -rf "$work"' EXIT
tiny=(-c tiny --set camera.renderer=cpu --set log.image_every=5)
# The run's step as its state.json says (0 before the first checkpoint).
step_of() { sed -n 's/^  "step": \([0-9]*\).*/\1/p' "$1/state.json" 2>/dev/null | head -n 1 || true; }

# A meta run killed between checkpoints and resumed, and a lastK fine-tune from it.
"$navrl" train-meta "${tiny[@]}" --set meta.steps=100000 --set meta.checkpoint_every=50 \
  --out "$work/meta" >/dev/null 2>>"$log" &
pid=$!
for _ in $(seq 1200); do
  [ "$(step_of "$work/meta")" -ge 250 ] 2>/dev/null && break
  sleep 0.1
done
sleep 0.3
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
pid=
step=$(step_of "$work/meta")
[ "${step:-0}" -ge 250 ] || { echo "python.sh: the meta run never reached step 250" >&2; exit 1; }
"$navrl" train-meta "${tiny[@]}" --set meta.steps=$((step + 400)) --set meta.checkpoint_every=50 \
  --out "$work/meta" --resume >/dev/null 2>>"$log"
"$navrl" finetune "${tiny[@]}" --set finetune.steps=300 --meta "$work/meta" --env condo \
  --train-type last2 --out "$work/last2" >/dev/null 2>>"$log"
"$venv/bin/python" tests/python_check.py tensorboard "$work/meta" "$work/last2"

"$navrl" export --onnx "$work/last2.onnx" --run "$work/last2" --fixture 32 >/dev/null
"$navrl" export --onnx "$work/meta.onnx" --run "$work/meta" --fixture 32 >/dev/null
"$venv/bin/python" tests/python_check.py onnx "$work/last2.onnx" "$work/meta.onnx"
