#!/usr/bin/env bash
# Alternated rounds of env steps/s on one pinned core: the box world condo, condo exported as
# glTF, the apartment and the generated halls at 64 and 227 px on this build, and the box condo
# on an earlier build's sim_rate (OLD) in the same round, so each round's ratios compare like
# with like. BENCHMARKS.md, "Mesh worlds", "At box-world speed".
#
#   target/release/examples/mesh_worlds DIR
#   target/release/navrl export-mesh --env condo --out DIR/condo_mesh.glb
#   benches/mesh_rounds.sh DIR [OLD_SIM_RATE] [ROUNDS]
set -euo pipefail
dir=${1:?usage: mesh_rounds.sh DIR [OLD_SIM_RATE] [ROUNDS]}
old=${2:-}
rounds=${3:-3}
new=target/release/examples/sim_rate
rate() { taskset -c 1 "$@" | grep -o 'env_steps_per_s=[0-9.]*'; }
for round in $(seq "$rounds"); do
  for px in 64 227; do
    for w in condo "$dir/condo_mesh.toml" apartment "$dir/hall20k.toml" "$dir/hall200k.toml"; do
      echo "round=$round px=$px world=$(basename "$w" .toml) build=new $(rate "$new" "$px" 1 cpu 2 "$w")"
    done
    if [ -n "$old" ]; then
      echo "round=$round px=$px world=condo build=old $(rate "$old" "$px" 1 cpu 2 condo)"
    fi
  done
done
