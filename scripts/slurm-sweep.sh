#!/usr/bin/env bash
# Run one evsim sweep as a Slurm job array of N shards, and merge the shards in a job that
# starts once every shard has succeeded (--dependency=afterok).
#
#   scripts/slurm-sweep.sh SPEC.toml N [OUTDIR]
#
# OUTDIR (default sweep-SPEC) gets runs-I.parquet per shard, all.parquet and all.csv, and the
# jobs' logs. It must be on a file system every node sees. Each task finds its shard from
# SLURM_ARRAY_TASK_ID/_COUNT/_MIN. A shard with failed runs still wrote its whole table
# (evsim exits 1); that counts as success here, and the merge reports how many failed.
#
# Environment: EVSIM (the binary; default: evsim on PATH, else target/release/evsim),
# CPUS_PER_TASK (threads per shard, default 1), SBATCH_ARGS (more sbatch options, e.g.
# "--partition=short --time=10"), WAIT=1 (wait for the merge, exit with its status).
# Prints the two job ids.
set -euo pipefail

usage() { echo "usage: $0 SPEC.toml N [OUTDIR]" >&2; exit 2; }
[ $# -ge 2 ] && [ $# -le 3 ] || usage
spec=$1 shards=$2
[[ $shards =~ ^[1-9][0-9]*$ ]] || { echo "$0: N must be a whole number >= 1, not '$shards'" >&2; exit 2; }
[ -f "$spec" ] || { echo "$0: no spec file $spec" >&2; exit 2; }
out=${3:-sweep-$(basename "${spec%.toml}")}

here=$(cd "$(dirname "$0")/.." && pwd)
if [ -z "${EVSIM:-}" ]; then
  EVSIM=$(command -v evsim || echo "$here/target/release/evsim")
fi
[ -x "$EVSIM" ] || { echo "$0: no evsim binary at $EVSIM (set EVSIM)" >&2; exit 2; }
EVSIM=$(realpath "$EVSIM")
spec=$(realpath "$spec")
mkdir -p "$out"
out=$(realpath "$out")
cpus=${CPUS_PER_TASK:-1}

# Nothing to submit if the spec is bad: evsim says why, in one line.
"$EVSIM" sweep "$spec" --dry-run >/dev/null

q() { printf '%q' "$1"; }
# The shard's table replaces any older one; exit 1 with a fresh table means failed runs only.
task="rm -f $(q "$out")/runs-\$SLURM_ARRAY_TASK_ID.parquet; \
$(q "$EVSIM") sweep $(q "$spec") --out $(q "$out")/runs-\$SLURM_ARRAY_TASK_ID.parquet --threads \${SLURM_CPUS_PER_TASK:-1}; \
rc=\$?; if [ \$rc = 1 ] && [ -f $(q "$out")/runs-\$SLURM_ARRAY_TASK_ID.parquet ]; then rc=0; fi; exit \$rc"

# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_ARGS:-} --job-name=evsim-sweep --array=0-$((shards - 1)) \
  --cpus-per-task="$cpus" --output="$out/slurm-%A_%a.out" --wrap="$task")
array=${array%%;*}

tables=""
for ((i = 0; i < shards; i++)); do tables+=" $(q "$out/runs-$i.parquet")"; done
merge="$(q "$EVSIM") merge$tables --out $(q "$out")/all.parquet --csv $(q "$out")/all.csv"

wait_flag=()
[ "${WAIT:-0}" = 1 ] && wait_flag=(--wait)
echo "array job $array: $shards shards of $spec into $out"
# shellcheck disable=SC2086
merge_job=$(sbatch --parsable ${SBATCH_ARGS:-} "${wait_flag[@]}" --job-name=evsim-merge \
  --dependency="afterok:$array" --kill-on-invalid-dep=yes --output="$out/slurm-merge-%j.out" \
  --wrap="$merge") || { status=$?; echo "merge job ${merge_job:-?} failed (exit $status): see $out/slurm-merge-*.out" >&2; exit "$status"; }
echo "merge job ${merge_job%%;*}: $out/all.parquet once every shard has succeeded"
