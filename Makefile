# The two entry points of the README, plus the checks they build on.
#   make run   - the main job: the default drive, its summary, CSV and plots in out/
#   make test  - the whole test suite, both feature sets, and the benches compiled
# Both install the Debian packages they need first (make deps).

CARGO ?= cargo
OUT   ?= out
SUDO  := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Debian's packages for the CVODE backend: SUNDIALS' headers and libraries, libclang for bindgen.
DEB_PACKAGES := libsundials-dev libclang-dev valgrind

.PHONY: deps run test test-default test-no-sundials bench-build bench memcheck memcheck-run fuzz analysis analysis-check peers test-peers

deps:
	@if [ ! -f /usr/include/sundials/sundials_config.h ] || [ ! -f /usr/include/cvode/cvode.h ] \
	    || ! ls /usr/lib/llvm-*/lib/libclang.so* /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1 \
	    || ! command -v cc >/dev/null || ! command -v valgrind >/dev/null; then \
	  echo "Installing $(DEB_PACKAGES) (SUNDIALS headers, libclang or valgrind missing)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $(DEB_PACKAGES) gcc libc6-dev; \
	fi

run: deps
	@mkdir -p $(OUT)
	$(CARGO) run --release --quiet -- simulate --csv $(OUT)/seed.csv --plot $(OUT)/seed.svg
	@echo "Wrote $(OUT)/seed.csv and $(OUT)/seed.svg"

test: deps test-default test-no-sundials bench-build memcheck-run analysis-check

test-default:
	$(CARGO) test --release

# The fallback build: no SUNDIALS, RK45 only.
test-no-sundials:
	$(CARGO) test --release --no-default-features

bench-build:
	$(CARGO) bench --no-run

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
	scripts/memcheck.sh

# docs/ANALYSIS.md and docs/figures/ from evsim's own runs; the check fails if they drifted.
analysis: deps
	$(CARGO) run --release --quiet --example analysis

analysis-check:
	$(CARGO) run --release --quiet --example analysis -- --check
