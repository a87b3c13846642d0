#!/usr/bin/env bash
# The `rust-version` both crates declare is the oldest Rust navrl builds with: no older than
# any dependency in Cargo.lock declares (cargo refuses those), no newer than the toolchain
# that builds and tests it here. Only one toolchain is installed, so "builds with" is the
# CI's build on this one; the dependencies' floor is what makes an older one impossible.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo metadata --format-version 1 --locked | python3 -c '
import json, subprocess, sys
meta = json.load(sys.stdin)
ver = lambda v: tuple(int(x) for x in v.split(".")[:3])
ours = {p["name"]: p.get("rust_version") for p in meta["packages"] if p["source"] is None}
theirs = [(p["rust_version"], p["name"]) for p in meta["packages"] if p["source"] and p.get("rust_version")]
floor, who = max(theirs, key=lambda t: ver(t[0]))
rustc = subprocess.run(["rustc", "--version"], capture_output=True, text=True, check=True).stdout.split()[1]
bad = []
for name, declared in sorted(ours.items()):
    if declared is None:
        bad.append(f"{name} declares no rust-version")
    elif ver(declared) != ver(floor):
        bad.append(f"{name} declares {declared}, but the newest a dependency needs is {floor} ({who})")
    elif ver(rustc.split("-")[0]) < ver(declared):
        bad.append(f"{name} declares {declared}, newer than this rustc {rustc}")
if bad:
    sys.exit("rust-version: " + "; ".join(bad))
names = " and ".join(sorted(ours))
print(f"rust-version {floor} for {names} ({who} needs it; rustc {rustc})")
'
