#!/usr/bin/env bash
# Time the default drives of the working tree against another commit, in one process,
# interleaved: scripts/bench-against.sh REV [ROUNDS]
#
# Builds REV's library under the crate name `evsim_base` (a git worktree in
# target/bench-against/), links both into benches/compare/harness.rs, and alternates
# batches of the two on every (scenario, solver, rtol) so that machine noise hits both alike.
# Prints medians per drive and the median of the per-round ratios with their range.
# EVSIM_BENCH_SOLVERS (cvode,rk45; also rodas) and EVSIM_BENCH_RTOLS (1e-6,1e-8) choose the
# drives, EVSIM_BENCH_OUTPUT_STEP the output grid (0.1 s; 1e3 for none, as the peers bench).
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
evsim = { path = "$root", default-features = false, features = ["sundials"] }
evsim_base = { path = "$base", default-features = false, features = ["sundials"] }

[profile.release]
debug = 1

[workspace]
TOML
cp benches/compare/harness.rs "$work/harness/src/main.rs"
cd "$work/harness"
CARGO_TARGET_DIR=$root/target/bench-against/target cargo run --release --quiet -- "$rev" "$rounds"
