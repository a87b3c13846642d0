#!/usr/bin/env bash
# Fuzzes every parser of outside input (navrl::inputs) and prints cases/s per target.
#   benches/fuzz.sh [CASES] [SECONDS]
# CASES (default 20000): seeded mutations of valid inputs per target, on stable, in release
# (examples/fuzz.rs). SECONDS (default 0: skipped): then each target coverage-guided under
# libFuzzer for that long (cargo fuzz, installed if missing; the stable toolchain through
# RUSTC_BOOTSTRAP=1), seeded with the same valid inputs; crashes land in fuzz/artifacts/.
set -euo pipefail
cd "$(dirname "$0")/.."
cases=${1:-20000}
secs=${2:-0}
cargo run --quiet --release --example fuzz -- --cases "$cases"
[ "$secs" -gt 0 ] || exit 0
command -v cargo-fuzz >/dev/null || cargo install --locked cargo-fuzz
cargo run --quiet --release --example fuzz -- --write-seeds fuzz/corpus >/dev/null
export RUSTC_BOOTSTRAP=1
printf '%-12s %10s %10s %8s  %s\n' target runs execs/s cov result
for f in fuzz/fuzz_targets/*.rs; do
  t=$(basename "$f" .rs)
  log=$(mktemp)
  if cargo fuzz run --release "$t" "fuzz/corpus/$t" -- -max_total_time="$secs" \
      -rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10 -print_final_stats=1 >"$log" 2>&1; then
    result=ok
  else
    result="FAILED (see $log)"
  fi
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 | cut -d' ' -f2)
  rate=$(awk -v r="${runs:-0}" -v s="$secs" 'BEGIN { printf "%.0f", r / s }')
  printf '%-12s %10s %10s %8s  %s\n' "$t" "${runs:-0}" "$rate" "${cov:-?}" "$result"
done
