#!/usr/bin/env bash
# The README's headline experiment on one machine in STREAMS parallel streams: the job graph
# of `navrl experiment --seeds SEEDS` (see `--plan`) run task by task, each stream taking the
# next task nobody has taken. Tasks are run directories with claims, so a cut-off sitting is
# resumed by running this again (finished runs reused, killed ones resumed from their last
# checkpoint). The report stage merges the table at the end; `navrl report OUT` shows what is
# done at any time.
#
#   benches/experiment.sh OUT [SEEDS] [STREAMS] [-- navrl experiment flags such as --set k=v]
#   NAVRL=target/release/navrl benches/experiment.sh runs/experiment-5 1,2,3,4,5 2
set -euo pipefail
OUT=${1:?usage: benches/experiment.sh OUT [SEEDS] [STREAMS] [-- flags]}
SEEDS=${2:-1,2,3,4,5}
STREAMS=${3:-2}
shift $(($# < 3 ? $# : 3))
[ "${1:-}" = "--" ] && shift
NAVRL=${NAVRL:-target/release/navrl}
exp=("$NAVRL" experiment --seeds "$SEEDS" --out "$OUT" "$@")

# Each seed's tasks as the plan lists them ("  e2e:3  trains OUT/seed-1/... (seed 1)"):
# the next seed's meta run early, so a stream waiting for one seed's e2e runs has a meta to
# train; within a seed every e2e run before the lastK runs that need them.
plan=$("${exp[@]}" --plan)
tasks_of() { sed -n "s/^  \($1:[0-9]*\)  trains .* (seed $2)\$/\1/p" <<<"$plan"; }
mapfile -t seeds < <(sed -n 's/^  meta:[0-9]*  trains .* (seed \([0-9]*\))$/\1/p' <<<"$plan")
order=()
for ((i = 0; i < ${#seeds[@]}; i++)); do
  [ "$i" = 0 ] && order+=($(tasks_of meta "${seeds[0]}"))
  [ $((i + 1)) -lt ${#seeds[@]} ] && order+=($(tasks_of meta "${seeds[i + 1]}"))
  order+=($(tasks_of e2e "${seeds[i]}") $(tasks_of lastk "${seeds[i]}"))
done

stream() {
  for t in "${order[@]}"; do
    # mkdir is atomic: exactly one stream takes a task in this sitting.
    mkdir "$OUT/.streams/$t" 2>/dev/null || continue
    # A task whose meta or e2e run is still training elsewhere says so; wait for it.
    until out=$("${exp[@]}" --task "$t" 2>&1); do
      if grep -q "is not finished" <<<"$out"; then
        sleep 15
      else
        echo "$out" >&2
        echo "stream $1: task $t failed" >&2
        return 1
      fi
    done
    echo "stream $1: $t done ($(date +%H:%M:%S))"
  done
}

# Marks from a cut-off sitting: the runs themselves say what is finished.
rm -rf "$OUT/.streams" && mkdir -p "$OUT/.streams"
pids=()
for ((i = 0; i < STREAMS; i++)); do
  stream "$i" &
  pids+=($!)
done
status=0
for p in "${pids[@]}"; do wait "$p" || status=1; done
[ "$status" = 0 ] || exit 1
"${exp[@]}" --task report:0
