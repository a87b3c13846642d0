#!/usr/bin/env bash
# The README's sim-to-real table: three Tello-kind meta policies (clean frames; the sensor's
# randomisation and H.264; the same and texture randomisation), each flown in Condo from 40
# starts on clean frames, on frames through the Tello's H.264 round trip, and on unseen
# textures, with no randomisation at test time. Reuses finished runs in runs/s2r.
#   benches/sim2real.sh [NAVRL_BINARY]        (about an hour on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-target/release/navrl}
D=runs/s2r
OFF=(--set sensor.light=0 --set sensor.tint=0 --set sensor.exposure=0 --set sensor.blur=0
     --set sensor.noise=0 --set sensor.h264_kbps=0 --set library.texture_variants=0)
meta() { # name, overrides...
  local name=$1; shift
  [ -f "$D/$name/state.json" ] && grep -q '"finished": true' "$D/$name/state.json" && return
  "$B" train-meta --config tello --set meta.steps=6000 "$@" --out "$D/$name"
}
meta meta-clean "${OFF[@]}"
meta meta-dr --set library.texture_variants=0
meta meta-dr-tex
for run in meta-clean meta-dr meta-dr-tex; do
  for cond in clean h264 unseen; do
    case $cond in
      clean) extra=();;
      h264) extra=(--set sensor.h264_kbps=3000);;
      unseen) extra=(--set library.unseen_fraction=1.0);;
    esac
    # Capped at 40 m: a policy that only turns never crashes, and flights end at the cap.
    "$B" eval-msf --config tello "${OFF[@]}" --set eval.max_distance_m=40 "${extra[@]}" \
      --run "$D/$run" --env condo > "$D/msf-$run-$cond.txt" 2>/dev/null
    echo "$run $cond done"
  done
done
python3 benches/sim2real_table.py "$D"
