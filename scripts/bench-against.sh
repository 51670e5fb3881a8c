#!/usr/bin/env bash
# Time the default drives of the working tree against another commit, interleaved:
# scripts/bench-against.sh REV [ROUNDS]
#
# Builds REV's library under the crate name `evsim_base` (a git worktree in
# target/bench-against/) and benches/compare/harness.rs twice, once on each library, as two
# worker processes (a CVODE and a CVODES build cannot share a process: the libraries export
# the same symbols). Alternates batches of the two, in rounds, on every (scenario, solver,
# rtol), so that machine noise hits both alike. Prints medians per drive and the median of
# the per-round ratios with their range.
# EVSIM_BENCH_SOLVERS (cvode,rk45; rodas if both have it), EVSIM_BENCH_RTOLS (1e-6,1e-8) and
# EVSIM_BENCH_OUTPUT_STEP (0.1 s, the library's default; 1e3 for no grid) choose the drives.
set -euo pipefail
cd "$(dirname "$0")/.."
rev=${1:?usage: scripts/bench-against.sh REV [ROUNDS]}
rounds=${2:-31}
root=$PWD
work=$root/target/bench-against
base=$work/base
rm -rf "$work/harness"
mkdir -p "$work/harness/src"
if [ -d "$base" ]; then git worktree remove --force "$base" >/dev/null 2>&1 || rm -rf "$base"; fi
git worktree prune
git worktree add --detach -q "$base" "$rev"
# The base as a plain library named evsim_base: no workspace, no dev-dependencies, no targets
# but the library.
python3 - "$base/Cargo.toml" <<'PY'
import sys
p = sys.argv[1]
out, keep = [], True
for line in open(p).read().splitlines():
    if line.startswith("["):
        keep = line.strip() not in ("[workspace]", "[dev-dependencies]") and not line.startswith("[[")
    if keep:
        # The C baseline is a dev-dependency, dropped above: so is the feature that names it.
        line = line.replace(', "evsim-c-baseline/vendored-sundials"', '')
        out.append(line.replace('name = "evsim"', 'name = "evsim_base"'))
open(p, "w").write("\n".join(out) + "\n")
PY
rm -rf "$base/src/main.rs" "$base/src/cli"
cat > "$work/harness/Cargo.toml" <<TOML
[package]
name = "evsim-bench-against"
version = "0.0.0"
edition = "2024"
publish = false

[dependencies]
# The library only: the drives need neither the CLI nor sweeps.
evsim = { path = "$root", default-features = false, features = ["sundials"], optional = true }
evsim_base = { path = "$base", default-features = false, features = ["sundials"], optional = true }

[features]
this = ["dep:evsim"]
base = ["dep:evsim_base"]

[profile.release]
debug = 1

[workspace]
TOML
cp benches/compare/harness.rs "$work/harness/src/main.rs"
(
  cd "$work/harness"
  for side in this base; do
    CARGO_TARGET_DIR=$root/target/bench-against/target cargo build --release --quiet --features "$side"
    cp "$root/target/bench-against/target/release/evsim-bench-against" "$work/worker-$side"
  done
)
python3 - "$work/worker-base" "$work/worker-this" "$rev" "$rounds" <<'PY'
import os, statistics, subprocess, sys
base, this, rev, rounds = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
workers = {k: subprocess.Popen([p], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
           for k, p in (("base", base), ("this", this))}
def run(side, req, reps):
    w = workers[side]
    w.stdin.write(f"{req} {reps}\n"); w.stdin.flush()
    line = w.stdout.readline()
    if not line:
        sys.exit(f"bench-against: the {side} worker failed on {req!r}")
    return float(line)
env = lambda k, d: [x.strip() for x in os.environ.get(k, d).split(",")]
solvers, rtols = env("EVSIM_BENCH_SOLVERS", "cvode,rk45"), env("EVSIM_BENCH_RTOLS", "1e-6,1e-8")
step = os.environ.get("EVSIM_BENCH_OUTPUT_STEP", "0.1")
print(f"machine: {os.cpu_count()} cores; {rounds} rounds; base = {rev}; two processes")
print(f"{'scenario':<10} {'solver':<6} {'rtol':>6} {'base':>12} {'this tree':>12} {'ratio':>8} {'ratio range':>16}")
for scenario in ("seed", "full-stop"):
    for solver in solvers:
        for rtol in rtols:
            req = f"{scenario} {solver} {rtol} {step}"
            probe = run("this", req, 3)
            reps = min(1000, max(1, int(0.02 / probe) + 1))  # about 20 ms a batch
            old, new, ratios = [], [], []
            for r in range(rounds):
                # Alternate which goes first, so neither always runs on a warmer machine.
                order = ("base", "this") if r % 2 == 0 else ("this", "base")
                t = {side: run(side, req, reps) for side in order}
                old.append(t["base"]); new.append(t["this"]); ratios.append(t["this"] / t["base"])
            print(f"{scenario:<10} {solver:<6} {float(rtol):>6.0e} {statistics.median(old)*1e6:>9.1f} µs "
                  f"{statistics.median(new)*1e6:>9.1f} µs {statistics.median(ratios):>8.3f} "
                  f"{min(ratios):>7.3f}–{max(ratios):<7.3f}")
for w in workers.values():
    w.stdin.close(); w.wait()
PY
