# pddsim: two commands set up a fresh Debian 12 machine and do the work.
#   make run    installs what is missing, builds, runs the reference device -> out/reference.h5
#   make test   installs what is missing, builds, runs every test and the linkage checks
SHELL := /bin/bash
DEBIAN_PACKAGES := libsundials-dev libhdf5-dev libclang-dev pkg-config hdf5-tools
export HDF5_DIR := /usr/lib/x86_64-linux-gnu/hdf5/serial
PDD := target/release/pdd

.PHONY: deps build run test test-slurm check-linkage hidden-effect-data hidden-effect-table clean

deps:
	@missing=""; for p in $(DEBIAN_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

build: deps
	cargo build --release --locked

run: build
	@mkdir -p out
	$(PDD) run -o out/reference.h5

check-linkage: build
	@echo "pdd links Debian's shared libraries:"; ldd $(PDD) | grep -E 'sundials|hdf5'
	@ldd $(PDD) | grep -E -q '=> (/usr)?/lib/x86_64-linux-gnu/libsundials_cvodes.so.6 ' || { echo "error: pdd does not load Debian's libsundials_cvodes.so.6"; exit 1; }
	@ldd $(PDD) | grep -E -q '=> (/usr)?/lib/x86_64-linux-gnu/libsundials_idas.so.5 ' || { echo "error: pdd does not load Debian's libsundials_idas.so.5"; exit 1; }
	@ldd $(PDD) | grep -E -q '=> (/usr)?/lib/x86_64-linux-gnu/libhdf5_serial.so' || { echo "error: pdd does not load Debian's serial HDF5"; exit 1; }
	@! ldd $(PDD) | grep -E -q 'libsundials_(cvode|ida)\.so|openmpi|mpich' || { echo "error: pdd links plain CVODE/IDA or an MPI HDF5"; exit 1; }

test: check-linkage
	cargo test --release --locked
	PDD=$(PDD) scripts/slurm-montecarlo.sh

# A one-node SLURM cluster on this machine (slurm-wlm and munge from Debian, installed if missing)
# runs the Monte Carlo as a 4-task job array and a merge job; the merged archive must be identical
# to the single-machine run (docs/scaling.md). About 15 s once the packages are installed.
test-slurm: build
	PDD=$(PDD) scripts/slurm-montecarlo.sh

# The model-gap workflow on every seed of data/hidden-effect (make test runs two): writes the
# confusion table of docs/effects.md to target/hidden-effect-confusion.md. Its 210 firings took
# 40 minutes on two cores when last measured (docs/effects.md, "Run time").
hidden-effect-table: build
	PDD_HIDDEN_EFFECT_SEEDS=10 cargo test --release --locked --test discrepancy hidden -- --nocapture

# Rebuilds data/hidden-effect and tests/hidden-effect/answers.json from the current model.
hidden-effect-data: build
	tests/hidden-effect/build.sh 10

clean:
	cargo clean
