# soap-rl: setup, build, run, test, bench. Every target installs what it needs on a fresh machine.
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
CARGO ?= cargo
# candle is fastest single-threaded on this class of machine (DESIGN §11).
export RAYON_NUM_THREADS ?= 1

include $(ROOT)/mk/gym.mk

RUN_DIR ?= runs/make-run

.PHONY: all setup tools build run test bench clean

all: build

## tools: cargo-nextest (the test runner), installed from crates.io when missing.
tools:
	@command -v cargo-nextest >/dev/null 2>&1 || $(CARGO) install cargo-nextest --locked

## setup: everything the tests need besides cargo's own fetches.
setup: tools gym-reference

## build: release binaries (tests run in release too: one build of candle serves both).
build:
	$(CARGO) build --release --workspace --bins

## run: train SOAP on corridor-l20 for the paper's 100k steps and print the final return.
run: build
	rm -rf $(RUN_DIR)
	$(ROOT)/target/release/learner --env corridor-l20 --algo soap --total-steps 100000 --seed 1 --run-dir $(RUN_DIR)
	@cat $(RUN_DIR)/summary.json; echo

## test: the whole suite (unit, reference-vector, gymnasium parity, training smoke, black-box CLI).
test: setup build
	$(CARGO) nextest run --release --workspace --no-fail-fast

## bench: criterion benchmarks of the GOA backward pass and one SOAP minibatch update.
bench:
	$(CARGO) bench -p soap-common

clean:
	$(CARGO) clean
	rm -rf .build runs
