#!/usr/bin/env bash
# valgrind memcheck over the CLI on both built-in scenarios and a sensitivity run, the SUNDIALS
# example ports and the CVODE test binaries (wrapper error paths, panics through callbacks,
# drops mid-run, every solver option, quadratures and sensitivities), once against the system
# SUNDIALS (6.4.1 on Debian 12) and once against the SUNDIALS 7.1.1 that sundials-sys vendors
# (built in $VENDORED_TARGET, default target, beside the system build). Pass `system` or `vendored` to run only
# one. Passes when every run reports "definitely lost: 0 bytes" and no invalid read or write.
# Takes a few minutes on a 2-core machine (the release builds included when cached).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "memcheck: valgrind is not installed (apt-get install valgrind)" >&2; exit 2; }
system_target=${CARGO_TARGET_DIR:-target}
vendored_target=${VENDORED_TARGET:-target}
versions=${1:-system vendored}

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

# memcheck_build LABEL TARGET_DIR [CARGO_FEATURE_ARGS...]
memcheck_build() {
  local label=$1 target=$2; shift 2
  local bin="$target/release"
  echo "memcheck: $label SUNDIALS"
  CARGO_TARGET_DIR=$target cargo build --release --quiet "$@" --bin evsim \
    --example cv_roberts_dns --example cv_direct_demo_ls --example cv_adv_diff_bnd
  # The test binaries of this build, as cargo names them (the builds share a target
  # directory, so the newest file of a name may be the other build's).
  local bins
  bins=$(CARGO_TARGET_DIR=$target cargo test --release --quiet "$@" --no-run --message-format=json \
    --test cvode_errors --test cvode_features --test integrators --test cvodes 2>/dev/null \
    | grep -o '"executable":"[^"]*"' | cut -d'"' -f4)
  test_bin() { echo "$bins" | grep "/$1-" | head -n 1; }

  # CVODE named: the default (auto) picks a native backend, and the C resources are the point.
  check "$label/simulate-seed"      0 "$bin/evsim" simulate --scenario seed --solver cvode --csv "$logdir/seed.csv"
  check "$label/simulate-full-stop" 0 "$bin/evsim" simulate --scenario full-stop --solver cvode --json
  check "$label/simulate-failure"   1 "$bin/evsim" simulate --solver cvode --max-steps 20 --csv "$logdir/fail.csv"
  check "$label/simulate-auto"      0 "$bin/evsim" simulate --scenario full-stop
  check "$label/bad-input"          2 "$bin/evsim" simulate --rtol 2
  # Forward sensitivities of the seed drive to all twelve parameters, with every output.
  check "$label/sensitivity-seed"   0 "$bin/evsim" sensitivity --csv "$logdir/sens.csv" \
    --trajectory --plot "$logdir/sens.svg"
  check "$label/sensitivity-refused" 2 "$bin/evsim" sensitivity --scenario realistic
  check "$label/cv_roberts_dns"     0 "$bin/examples/cv_roberts_dns"
  check "$label/cv_direct_demo_ls"  0 "$bin/examples/cv_direct_demo_ls"
  check "$label/cv_adv_diff_bnd"    0 "$bin/examples/cv_adv_diff_bnd"
  # Tests run single-threaded under valgrind, the panicking ones included.
  check "$label/cvode-error-tests"   0 "$(test_bin cvode_errors)" --test-threads=1
  check "$label/cvode-feature-tests" 0 "$(test_bin cvode_features)" --test-threads=1
  check "$label/integrator-tests"    0 "$(test_bin integrators)" --test-threads=1
  # Quadratures and forward sensitivities (every corrector, analytic and difference quotients,
  # restarts, failing and panicking callbacks).
  check "$label/cvodes-tests"        0 "$(test_bin cvodes)" --test-threads=1
}

mkdir -p "$logdir/system" "$logdir/vendored"
for version in $versions; do
  case $version in
    system)   memcheck_build system "$system_target" ;;
    vendored) memcheck_build vendored "$vendored_target" ${VENDORED_FEATURES:---features sundials-vendored} ;;
    *) echo "memcheck: unknown version '$version' (system or vendored)" >&2; exit 2 ;;
  esac
done
[ $status = 0 ] && echo "memcheck: all runs clean (0 bytes definitely lost, no invalid reads or writes)"
exit $status
