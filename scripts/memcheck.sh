#!/usr/bin/env bash
# valgrind memcheck over the CLI on both built-in scenarios, the cvRoberts_dns example and the
# CVODE test binaries (wrapper error paths, panics through callbacks, drops mid-run).
# Passes when every run reports "definitely lost: 0 bytes" and no invalid read or write.
# Takes about a minute on a 2-core machine (release build included when cached).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "memcheck: valgrind is not installed (apt-get install valgrind)" >&2; exit 2; }

cargo build --release --quiet --bin evsim --example cv_roberts_dns
cargo test --release --quiet --no-run --test cvode_errors --test integrators 2>/dev/null
# The test binaries cargo just built (newest of each name).
test_bin() { ls -t target/release/deps/"$1"-* | grep -v '\.d$' | head -n 1; }

logdir=$(mktemp -d)
status=0
# check NAME EXPECTED_EXIT_CODE COMMAND...
check() {
  local name=$1 expected=$2; shift 2
  local log="$logdir/$name.log" rc=0
  # --error-exitcode=99 flags invalid reads/writes and definite leaks; the program's own exit
  # code (1 for the deliberate solver failure) must be the expected one.
  valgrind --leak-check=full --errors-for-leak-kinds=definite --error-exitcode=99 \
    --log-file="$log" "$@" >/dev/null 2>&1 || rc=$?
  if [ "$rc" != "$expected" ]; then
    echo "memcheck: FAIL  $name: exit code $rc, expected $expected (see $log)"; status=1; return
  fi
  if ! grep -q "definitely lost: 0 bytes" "$log" && ! grep -q "All heap blocks were freed" "$log"; then
    echo "memcheck: FAIL  $name: memory definitely lost (see $log)"; status=1; return
  fi
  if grep -qE "Invalid (read|write)" "$log"; then
    echo "memcheck: FAIL  $name: invalid access (see $log)"; status=1; return
  fi
  echo "memcheck: ok    $name ($(grep -E 'definitely lost|All heap blocks' "$log" | head -n 1 | sed 's/^==[0-9]*== *//'))"
}

# CVODE named: the default (auto) picks a native backend, and the C resources are the point.
check simulate-seed      0 target/release/evsim simulate --scenario seed --solver cvode --csv "$logdir/seed.csv"
check simulate-full-stop 0 target/release/evsim simulate --scenario full-stop --solver cvode --json
check simulate-failure   1 target/release/evsim simulate --solver cvode --max-steps 20 --csv "$logdir/fail.csv"
check simulate-auto      0 target/release/evsim simulate --scenario full-stop
check bad-input          2 target/release/evsim simulate --rtol 2
check cv_roberts_dns     0 target/release/examples/cv_roberts_dns
# Tests run single-threaded under valgrind, the panicking one included.
check cvode-error-tests  0 "$(test_bin cvode_errors)" --test-threads=1
check integrator-tests   0 "$(test_bin integrators)" --test-threads=1
[ $status = 0 ] && echo "memcheck: all runs clean (0 bytes definitely lost, no invalid reads or writes)"
exit $status
