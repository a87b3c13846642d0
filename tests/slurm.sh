#!/usr/bin/env bash
# The experiment matrix through a real Slurm: installs Debian's slurmctld, slurmd and munge,
# starts a one-node cluster on this machine (all its CPUs as slots), submits the tiny-preset
# matrix with two seeds through `navrl experiment --submit slurm`, waits for the jobs
# (bounded), and checks that the merged table equals, number for number, the one a single
# `navrl experiment` process writes for the same config. Stops the daemons at the end.
# Needs root (or sudo) for the packages and the daemons.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=$(command -v sudo || true)
[ "$(id -u)" = 0 ] && SUDO=
# Installing packages and starting daemons needs root: a newcomer's account without it (or
# with a sudo that asks for a password) skips this check rather than failing the test command.
if [ "$(id -u)" != 0 ] && { [ -z "$SUDO" ] || ! $SUDO -n true 2>/dev/null; }; then
  echo "tests/slurm.sh: skipped: needs root or password-less sudo to install and start Slurm's daemons" >&2
  exit 0
fi

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v sbatch >/dev/null \
  || ! command -v munged >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq slurmctld slurmd slurm-client munge >/dev/null
fi

# The binary `cargo test` builds (and links to target/debug/navrl again when fresh): a plain
# `cargo build` resolves the dependencies' features without the dev-dependencies and so
# compiles burn, wgpu and parry a second time.
cargo test --workspace --locked --quiet --no-run
NAVRL="$PWD/target/debug/navrl"
WORK=$(mktemp -d /tmp/navrl-slurm.XXXXXX)
HOST=$(hostname -s)
export SLURM_CONF="$WORK/slurm.conf"
mkdir -p "$WORK/state" "$WORK/spool"
cat >"$SLURM_CONF" <<EOF
ClusterName=navrl-test
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$HOST CPUs=$(nproc) State=UNKNOWN
PartitionName=navrl Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF

munged_pid=
stop() {
  # By their config file: the pid files live in $WORK, which may be gone by now.
  $SUDO pkill -f -- "-f $SLURM_CONF" 2>/dev/null || true
  [ -n "$munged_pid" ] && $SUDO kill "$munged_pid" 2>/dev/null || true
  # slurmctld saves its state into $WORK/state as it shuts down: removing the folder under it
  # races that write, so wait (bounded) until the daemons are gone.
  for _ in $(seq 1 50); do
    pgrep -f -- "-f $SLURM_CONF" >/dev/null || break
    sleep 0.2
  done
  $SUDO rm -rf "$WORK" || echo "slurm test: could not remove $WORK" >&2
}
fail() {
  echo "slurm test: $*" >&2
  for f in "$WORK"/slurmctld.log "$WORK"/slurmd.log "$WORK"/run/slurm/*.log; do
    [ -f "$f" ] && { echo "== $f"; tail -n 30 "$f"; } >&2
  done
  exit 1
}
trap stop EXIT

# munge authenticates every Slurm message; it insists on owning its folders.
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  $SUDO mkdir -p /run/munge /var/log/munge /var/lib/munge
  $SUDO chown -R munge:munge /run/munge /var/log/munge /var/lib/munge /etc/munge
  [ -f /etc/munge/munge.key ] || $SUDO su -s /bin/sh munge -c '/usr/sbin/mungekey --create'
  $SUDO su -s /bin/sh munge -c /usr/sbin/munged
  sleep 1
  munged_pid=$(pgrep -n -x munged || true)
  munge -n | unmunge >/dev/null || fail "munged does not answer"
fi
$SUDO env SLURM_CONF="$SLURM_CONF" slurmctld -f "$SLURM_CONF"
sleep 2
$SUDO env SLURM_CONF="$SLURM_CONF" slurmd -f "$SLURM_CONF"
for _ in $(seq 1 30); do
  sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' && break
  sleep 1
done
sinfo -h -o %t | grep -qE '^(idle|mix|alloc)' || fail "the node did not come up: $(sinfo 2>&1)"

ARGS=(-c tiny --set meta.steps=60 --set meta.switch_every=40 --set finetune.steps=40
  --set finetune.e2e_steps=40 --set eval.starts=3 --set camera.renderer=cpu
  --rows condo:rotated --seeds 1,2)
"$NAVRL" experiment "${ARGS[@]}" --out "$WORK/run" --submit slurm | tee "$WORK/submitted.txt"
ids=$(awk '/submitted stage/ {print $NF}' "$WORK/submitted.txt" | paste -sd, -)
[ -n "$ids" ] || fail "nothing submitted"

# Wait for the four stages (at most 15 minutes); a failed task leaves its dependents pending
# on a dependency that can never be satisfied.
deadline=$((SECONDS + 900))
while [ -n "$(squeue -h -j "$ids" 2>/dev/null)" ]; do
  if squeue -h -j "$ids" -o %r | grep -q DependencyNeverSatisfied; then
    fail "a stage failed: $(squeue -j "$ids" 2>&1)"
  fi
  [ $SECONDS -lt $deadline ] || fail "jobs still queued after 15 minutes: $(squeue 2>&1)"
  sleep 3
done
[ -f "$WORK/run/msf.md" ] || fail "the report stage wrote no table"

"$NAVRL" experiment "${ARGS[@]}" --out "$WORK/one" >/dev/null
diff "$WORK/one/msf.md" "$WORK/run/msf.md" || fail "the Slurm table differs from one process's"
diff "$WORK/one/msf.csv" "$WORK/run/msf.csv" || fail "the Slurm CSV differs from one process's"
echo "slurm: the matrix through sbatch (jobs $ids) gives the one-process table:"
cat "$WORK/run/msf.md"
