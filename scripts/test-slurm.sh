#!/usr/bin/env bash
# make test-slurm: a real one-node Slurm cluster on this machine runs a sweep of a few
# hundred runs as 4 shards through scripts/slurm-sweep.sh; the merged table must equal the
# same sweep run in one piece, row for row (pyarrow compares them), and pyarrow must read
# the Parquet back equal to the CSV.
#
# Needs root (apt-get, munged, slurmd). Starts munged, slurmctld and slurmd with their
# configuration, sockets, state and logs in a scratch directory (nothing under /etc/slurm),
# and stops exactly those daemons, by the pids in their pid files, whatever happens. When
# Slurm cannot start, it fails with the daemons' own error lines.
#
# Environment: PYTHON (a Python with pyarrow; default: the venv scripts/check_parquet.py
# makes), KEEP=1 keeps the scratch directory.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)

fail() { echo "test-slurm: FAILED: $*" >&2; exit 1; }
[ "$(id -u)" = 0 ] || fail "needs root (munged and slurmd run as root here)"

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null \
    || ! python3 -c "import ensurepip, venv" 2>/dev/null; then
  echo "test-slurm: installing slurm-wlm, munge and python3-venv"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    slurm-wlm munge python3-venv >/dev/null
fi

evsim=$repo/target/release/evsim
cargo build --release --quiet
python=${PYTHON:-$(scripts/check_parquet.py --venv)}

D=$(mktemp -d /tmp/evsim-slurm.XXXXXX)
chmod 755 "$D"
H=$(hostname -s)
export SLURM_CONF=$D/slurm.conf
started=()

stop_daemons() {
  local status=$?
  for pidfile in "${started[@]}"; do
    if [ -s "$pidfile" ]; then
      pid=$(cat "$pidfile")
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -9 "$pid" 2>/dev/null || true
    fi
  done
  if [ "${KEEP:-0}" = 1 ] || [ "$status" != 0 ]; then
    echo "test-slurm: scratch directory kept: $D" >&2
  else
    rm -rf "$D"
  fi
  exit "$status"
}
trap stop_daemons EXIT

# Show the daemons' errors and fail: the exact reason Slurm could not start or run.
slurm_fail() {
  echo "test-slurm: FAILED: $*" >&2
  for log in "$D"/log/*.log; do
    [ -f "$log" ] || continue
    echo "--- $log (errors)" >&2
    grep -iE "error|fatal" "$log" | tail -n 20 >&2 || tail -n 20 "$log" >&2
  done
  exit 1
}

# munged: own key, socket and pid file, run as the munge user.
mkdir -p "$D"/{munge,spool,state,log,out}
dd if=/dev/urandom bs=1 count=1024 of="$D/munge/munge.key" status=none
chown -R munge:munge "$D/munge"
chmod 700 "$D/munge"
chmod 400 "$D/munge/munge.key"
socket=$D/munge/munge.socket
started+=("$D/munge/munged.pid")
su -s /bin/sh munge -c "/usr/sbin/munged --force --key-file=$D/munge/munge.key --socket=$socket \
  --pid-file=$D/munge/munged.pid --log-file=$D/munge/munged.log --seed-file=$D/munge/munged.seed" \
  || { cat "$D/munge/munged.log" >&2 2>/dev/null; fail "munged did not start"; }
munge --socket="$socket" -n | unmunge --socket="$socket" >/dev/null \
  || fail "munge cannot encode and decode a credential: $(munge --socket="$socket" -n 2>&1 | head -n 1)"

cat > "$SLURM_CONF" <<EOF
ClusterName=evtest
SlurmctldHost=$H
SlurmUser=root
SlurmdUser=root
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
MailProg=/bin/true
NodeName=$H CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=$H Default=YES MaxTime=INFINITE State=UP
EOF

started+=("$D/slurmctld.pid")
/usr/sbin/slurmctld -f "$SLURM_CONF" || slurm_fail "slurmctld did not start"
started+=("$D/slurmd.pid")
/usr/sbin/slurmd -f "$SLURM_CONF" || slurm_fail "slurmd did not start"
state=""
for _ in $(seq 120); do
  state=$(sinfo -h -N -o %t 2>/dev/null | head -n 1 || true)
  [ "$state" = idle ] && break
  sleep 0.5
done
[ "$state" = idle ] || slurm_fail "node $H not idle after 60 s (sinfo says '${state:-nothing}')"
echo "test-slurm: one-node cluster up ($H, $(nproc) CPUs)"

# A sweep of 300 runs: the seed drive over mass, capacity and brake torque.
spec=$D/spec.toml
cat > "$spec" <<'EOF'
solver = "rk45"
rtol = 1e-6
[[axis]]
key = "parameters.mass"
linear = { from = 150.0, to = 250.0, count = 10 }
[[axis]]
key = "parameters.capacity_ah"
log = { from = 90.0, to = 270.0, count = 6 }
[[axis]]
key = "parameters.brake_torque"
lhs = { from = 100.0, to = 300.0, count = 5, seed = 11 }
EOF

"$evsim" sweep "$spec" --out "$D/whole.parquet" --csv "$D/whole.csv" --threads 2
"$python" scripts/check_parquet.py "$D/whole.parquet" "$D/whole.csv" --runs 300

start=$(date +%s)
WAIT=1 EVSIM=$evsim SBATCH_ARGS="--time=10" scripts/slurm-sweep.sh "$spec" 4 "$D/out" \
  || { cat "$D"/out/slurm-*.out >&2 2>/dev/null || true; slurm_fail "the sharded sweep or its merge failed"; }
echo "test-slurm: 4 shards and the merge ran through Slurm in $(( $(date +%s) - start )) s"
for i in 0 1 2 3; do
  [ -f "$D/out/runs-$i.parquet" ] || slurm_fail "shard $i wrote no table"
done
"$python" scripts/check_parquet.py "$D/out/all.parquet" "$D/out/all.csv" --runs 300 --same "$D/whole.parquet"
echo "test-slurm: merged table equals the unsharded one, row for row"
