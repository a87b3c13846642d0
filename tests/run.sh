#!/usr/bin/env bash
# The test command: every Rust test (one build), the kernel and model tests again under each
# narrower vector level, then the scripts that reuse that build (djitellopy, Python, Slurm).
# Ends with the list of what was skipped and why, so a skip is seen, not assumed away.
set -euo pipefail
cd "$(dirname "$0")/.."
log=target/test-output.log
mkdir -p target
: >"$log"
# Each step's output goes to the terminal and to the log the skip list is read from.
step() { "$@" 2>&1 | tee -a "$log"; }

step cargo test --workspace --locked
# NAVRL_SIMD caps every thread a kernel forks to, so these runs take the narrower paths
# throughout (`simd::tests::navrl_simd_caps_the_process` checks the cap took). The binaries
# are the ones the build above made: `cargo test -p` would resolve other features and build
# burn a second time.
# One listing of what the build made: `navrl_kernels lib`, `navrl lib`, `tests test`, ...
built=$(cargo test --workspace --locked --no-run --message-format=json 2>/dev/null |
  python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable"):
        print(m["target"]["name"], m["target"]["kind"][0], m["executable"])')
exe() { awk -v n="$1" -v k="$2" '$1 == n && $2 == k { print $3 }' <<<"$built"; }
kernels_lib=$(exe navrl_kernels lib) navrl_lib=$(exe navrl lib) integration=$(exe tests test)
for level in scalar avx2; do
  echo "== the kernel and model tests under NAVRL_SIMD=$level" | tee -a "$log"
  step env NAVRL_SIMD=$level "$kernels_lib" -q
  step env NAVRL_SIMD=$level "$navrl_lib" -q model:: parallel rl::adam render::
  step env NAVRL_SIMD=$level "$integration" -q kernels:: render::column_renderer mesh::the_mesh_column_renderer mesh::every_box_world
done
step tests/djitellopy.sh
step tests/python.sh
step tests/slurm.sh

echo "== skipped"
grep -E '^SKIPPED |: skipped|^SKIPPED \[' "$log" | sort | uniq -c || echo "nothing"
