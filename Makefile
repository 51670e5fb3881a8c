# The two entry points of the README, plus the checks they build on.
#   make run   - the main job: the default drive, its summary, CSV and plots in out/
#   make test  - the whole test suite against the system SUNDIALS (Debian's 6.4.1) and
#                without SUNDIALS, every test that reaches SUNDIALS against the 7.1.1 that
#                sundials-sys vendors; the
#                benches compiled, valgrind on both SUNDIALS versions, the analysis check,
#                sweeps through a one-node Slurm cluster
# Both install the Debian packages they need first (make deps).

CARGO ?= cargo
OUT   ?= out
SUDO  := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# The three test builds share one target directory: Cargo keys every artefact by its
# features, so they do not invalidate each other, and the dependencies (resolved to the same
# features everywhere, see Cargo.toml) are compiled once.
VENDORED_TARGET ?= target
VENDORED_FEATURES := --no-default-features --features sundials-vendored,cli
# Debian's packages for the CVODE backend: SUNDIALS' headers and libraries, libclang for
# bindgen, cmake for the vendored SUNDIALS 7 build, valgrind for the memcheck.
DEB_PACKAGES := libsundials-dev libclang-dev cmake valgrind

.PHONY: deps run test test-default test-vendored test-no-sundials bench-build bench memcheck memcheck-run lint fuzz analysis analysis-check test-slurm peers test-peers

deps:
	@if [ ! -f /usr/include/sundials/sundials_config.h ] || [ ! -f /usr/include/cvodes/cvodes.h ] \
	    || ! ls /usr/lib/llvm-*/lib/libclang.so* /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1 \
	    || ! command -v cc >/dev/null || ! command -v cmake >/dev/null || ! command -v valgrind >/dev/null; then \
	  echo "Installing $(DEB_PACKAGES) (SUNDIALS headers, libclang, cmake or valgrind missing)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $(DEB_PACKAGES) gcc libc6-dev; \
	fi

run: deps
	@mkdir -p $(OUT)
	$(CARGO) run --release --quiet -- simulate --csv $(OUT)/seed.csv --plot $(OUT)/seed.svg
	@echo "Wrote $(OUT)/seed.csv and $(OUT)/seed.svg"

test: deps test-default test-vendored test-no-sundials bench-build memcheck-run analysis-check test-slurm

# Each run announces itself with a "== test run:" line, which .ci/run totals by.
test-default:
	@echo "== test run: system SUNDIALS ($$(sed -n 's/^#define SUNDIALS_VERSION "\(.*\)"/\1/p' /usr/include/sundials/sundials_config.h))"
	$(CARGO) test --release

# SUNDIALS 7.1.1 from the source sundials-sys vendors, built with cmake and linked statically:
# the unit tests, the doctests and every test file that runs CVODE or CVODES (the wrapper, the
# SUNDIALS examples, quadratures, sensitivities, the model, the variants, cycles, the CLI).
# The files that never reach SUNDIALS (native backends, plots, sweeps, input handling) run in
# the other two builds; running them here would only compile them a third time.
VENDORED_TESTS := --lib --bins --test architecture --test cli --test cvode_errors \
	--test cvode_features --test cvodes --test cycles --test integrators --test model_validation \
	--test quadratures --test reliability --test sensitivities --test sundials_examples --test variants
test-vendored:
	@echo "== test run: vendored SUNDIALS 7.1.1"
	CARGO_TARGET_DIR=$(VENDORED_TARGET) $(CARGO) test --release $(VENDORED_FEATURES) $(VENDORED_TESTS)
	CARGO_TARGET_DIR=$(VENDORED_TARGET) $(CARGO) test --release $(VENDORED_FEATURES) --doc

# The fallback build: no SUNDIALS (the native backends only), with the command line; and the
# lean library (no clap, indicatif or plotters) checked to build and to pull none of them.
test-no-sundials:
	@echo "== test run: no SUNDIALS (native backends only)"
	$(CARGO) test --release --no-default-features --features cli
	$(CARGO) build --release --lib --no-default-features --features sundials
	@if $(CARGO) tree --no-default-features --features sundials -e normal | grep -E '^.*(clap|indicatif|plotters) v'; then \
	  echo "the lean library pulls a CLI dependency"; exit 1; fi

bench-build:
	$(CARGO) bench --no-run

# clippy on the three builds (not part of `make test`: it compiles everything once more).
lint: deps
	$(CARGO) clippy --release --all-targets -- -D warnings
	CARGO_TARGET_DIR=$(VENDORED_TARGET) $(CARGO) clippy --release --all-targets $(VENDORED_FEATURES) -- -D warnings
	$(CARGO) clippy --release --all-targets --no-default-features --features cli -- -D warnings
	$(CARGO) clippy --release --lib --no-default-features -- -D warnings

bench: deps
	$(CARGO) bench

# The peers bench (benches/peers, not built by the targets above): evsim's drives ported to
# diffsol and ode_solvers, checked against an evsim reference, timed interleaved beside every
# evsim backend, then the throughput batch. Output in target/peers/. PEERS_ARGS="--rounds 21".
peers: deps
	$(CARGO) run --release -p evsim-peers -- $(PEERS_ARGS)

test-peers: deps
	$(CARGO) test --release -p evsim-peers

memcheck: deps memcheck-run

memcheck-run:
	VENDORED_TARGET=$(VENDORED_TARGET) VENDORED_FEATURES="$(VENDORED_FEATURES)" scripts/memcheck.sh

# docs/ANALYSIS.md and docs/figures/ from evsim's own runs; the check fails if they drifted.
analysis: deps
	$(CARGO) run --release --quiet --example analysis

analysis-check:
	$(CARGO) run --release --quiet --example analysis -- --check

# A real one-node Slurm cluster (slurm-wlm, munge; installed if missing) runs a sweep as a
# 4-task job array through scripts/slurm-sweep.sh; the merge must equal the unsharded sweep,
# and pyarrow (in a venv) must read the Parquet back equal to the CSV. Needs root.
test-slurm: deps
	@echo "== test run: slurm"
	scripts/test-slurm.sh
