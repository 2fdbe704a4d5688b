# soap-rl: setup, build, run, test, bench. Every target installs what it needs on a fresh machine.
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
CARGO ?= cargo
# candle is fastest single-threaded on this class of machine (2 cores, small networks).
export RAYON_NUM_THREADS ?= 1

# Plain `make` builds; the included files define targets of their own before `all`.
.DEFAULT_GOAL := all

include $(ROOT)/mk/gym.mk
include $(ROOT)/mk/atari.mk
include $(ROOT)/mk/mujoco.mk
include $(ROOT)/mk/pytools.mk
include $(ROOT)/mk/python.mk
include $(ROOT)/mk/video.mk
include $(ROOT)/mk/deploy.mk
include $(ROOT)/mk/fonts.mk
include $(ROOT)/mk/cuda.mk
include $(ROOT)/mk/peers.mk

# Cargo features and build prerequisites of the optional native parts (MuJoCo, the gymnasium bridge).
CARGO_FEATURES := $(MUJOCO_CARGO_FEATURES) $(GYM_CARGO_FEATURES)
BUILD_DEPS := $(MUJOCO_BUILD_DEPS) $(GYM_BUILD_DEPS)

RUN_DIR ?= runs/make-run

.PHONY: all setup tools build run test test-run lint fmt-check clippy bench bench-cluster bench-mujoco bench-gym bench-peers clean \
  figures figures-mujoco paper-corridor paper-cartpole paper-mujoco paper-popgym paper-minigrid paper-atari

all: build

## tools: cargo-nextest (a faster test runner with per-test timeouts), built from crates.io when
## missing. Optional: `make test` uses it when it is installed and `cargo test` otherwise, so a
## fresh machine does not spend minutes compiling it before the first test.
tools:
	@command -v cargo-nextest >/dev/null 2>&1 || $(CARGO) install cargo-nextest --locked

## setup: everything the tests need besides cargo's own fetches.
setup: gym-reference py-tools python-package video-tools fonts $(MUJOCO_SETUP) $(GYM_SETUP)

## build: release binaries (tests run in release too: one build of candle serves both).
build: $(BUILD_DEPS)
	$(CARGO) build --release --workspace --bins $(CARGO_FEATURES)

## run: train SOAP on corridor-l20 for the paper's 100k steps with a learner and 2 actor processes
## on loopback (shared memory; one env each, so ppo.n_envs=2), and print the final return.
run: build
	rm -rf $(RUN_DIR)
	$(ROOT)/target/release/learner --env corridor-l20 --algo soap --total-steps 100000 --seed 1 \
	  --set ppo.n_envs=2 --listen 127.0.0.1:0 --local-actors 2 --run-dir $(RUN_DIR)
	@cat $(RUN_DIR)/summary.json; echo

## test: lint, the Kubernetes manifests, then the whole suite (unit, reference-vector, gymnasium
## parity, training smoke, black-box CLI, hostile probe), then the short fault schedule against the
## compose cluster (make fault-schedule-short, ~2 min) when a Docker daemon is reachable.
test: setup build lint k8s-validate
	$(MAKE) --no-print-directory test-run
	@if docker info >/dev/null 2>&1; then \
	  $(MAKE) --no-print-directory fault-schedule-short; \
	else \
	  echo "SKIP  fault-schedule-short: no Docker daemon reachable (docker info failed)"; \
	fi

## test-run: the suite alone. With cargo-nextest (`make tools`): one process per test and the
## timeouts of .config/nextest.toml. Without it: `cargo test` on the same targets nextest runs
## (--lib --bins --tests: no doctests; same profile and features, so nothing extra to compile),
## every binary run (--no-fail-fast), tests of one binary in threads of one process; stable
## cargo test has no per-test timeout, so the whole run is bounded by TEST_TIMEOUT seconds.
TEST_TIMEOUT ?= 3600
test-run:
	@if $(CARGO) nextest --version >/dev/null 2>&1; then \
	  echo "$(CARGO) nextest run --release --workspace --no-fail-fast $(CARGO_FEATURES)"; \
	  $(CARGO) nextest run --release --workspace --no-fail-fast $(CARGO_FEATURES); \
	else \
	  echo "cargo-nextest not installed (make tools): running the suite with cargo test"; \
	  timeout $(TEST_TIMEOUT) $(CARGO) test --release --workspace --lib --bins --tests --no-fail-fast $(CARGO_FEATURES); \
	fi

## lint: rustfmt and clippy (warnings are errors), as `make test` runs them. Release, with the
## features of the build, so clippy reuses the build's build-script outputs and proc macros.
lint: fmt-check clippy

fmt-check:
	$(CARGO) fmt --all --check

clippy: $(BUILD_DEPS)
	$(CARGO) clippy --release --workspace --all-targets $(CARGO_FEATURES) -- -D warnings

## bench: criterion benchmarks of the GOA backward pass, the FMA peak and GEMM rates, one SOAP
## minibatch step (candle vs the fast path, 1 and 2 threads); then whole 100k-step SOAP runs on
## corridor-l20 and CartPole-v1, candle vs fast in the same process (train/benches/train_wall.rs).
bench: $(BUILD_DEPS)
	$(CARGO) bench -p soap-common
	$(if $(MUJOCO_CARGO_FEATURES),$(CARGO) bench -p soap-envs --features mujoco)
	$(CARGO) bench -p soap-train --bench train_wall

## bench-mujoco: env steps/s of every MuJoCo env, Rust vs gymnasium's env.step loop, one run.
bench-mujoco: $(BUILD_DEPS)
	$(CARGO) bench --workspace $(CARGO_FEATURES) --bench mujoco_steps

## bench-gym: env steps/s of gym:CartPole-v1 through the bridge vs a plain Python loop over the
## same gymnasium env vs the native CartPole-v1, one run (SOAP_BENCH_STEPS sets the steps); then
## agent steps/s of gym:BreakoutNoFrameskip-v4 (SB3 Atari preprocessing, 4 stacked frames).
bench-gym: $(BUILD_DEPS)
	$(CARGO) bench --workspace $(CARGO_FEATURES) --bench gym_steps
	$(CARGO) bench --workspace $(CARGO_FEATURES) --bench atari_steps

## bench-cluster: the distributed learner's figures. (1) cluster_bench: end-to-end env steps/s of
## learner + N local actors (N = 1, 2, 4 x 8 envs) on corridor-l20 and CartPole-v1, sync/async,
## shm/gRPC, against the in-process learner with the same n_envs (~9 min on 2 cores; table also in
## runs/bench-cluster/table.md; BENCH_STEPS sets the per-run budget). (2) the gRPC transport alone
## (train/benches/transport.rs: chunk MB/s and chunks/s, weights latency to 4 subscribers) and
## its shm counterpart (proto/benches/shm.rs). RSS over a 10-minute async run: tests/bench/rss.sh.
BENCH_STEPS ?= 100000
bench-cluster: build
	$(ROOT)/target/release/cluster_bench --steps $(BENCH_STEPS)
	$(CARGO) bench -p soap-train --bench transport
	$(CARGO) bench -p soap-proto --bench shm

clean:
	$(CARGO) clean
	rm -rf .build runs

## paper-corridor / paper-cartpole / paper-mujoco: the shipped sweeps (experiments/*.toml) into
## runs/paper-*/ : every run's dir, table.md and table.csv beside the paper's numbers, one PNG of
## learning curves per env. Resumable: run again after a stop and finished runs are skipped.
## JOBS=N runs N at a time (default: the cores).
SWEEP = $(ROOT)/target/release/learner sweep $(if $(JOBS),--jobs $(JOBS))
paper-corridor: build
	$(SWEEP) $(ROOT)/experiments/corridor.toml --out runs/paper-corridor
paper-cartpole: build
	$(SWEEP) $(ROOT)/experiments/cartpole.toml --out runs/paper-cartpole
paper-mujoco: build
	$(SWEEP) $(ROOT)/experiments/mujoco.toml --out runs/paper-mujoco
	$(SWEEP) $(ROOT)/experiments/mujoco-ant-v4obs.toml --out runs/paper-mujoco-ant-v4obs
## paper-popgym / paper-minigrid: memory tasks the paper did not run, through the gym bridge.
paper-popgym: build
	$(SWEEP) $(ROOT)/experiments/popgym.toml --out runs/paper-popgym
paper-minigrid: build
	$(SWEEP) $(ROOT)/experiments/minigrid.toml --out runs/paper-minigrid
## paper-atari: SOAP vs PPO on Breakout and Pong at 1M steps (experiments/atari.toml).
paper-atari: build
	$(SWEEP) $(ROOT)/experiments/atari.toml --out runs/paper-atari

## figures / figures-mujoco: the learning figures, now the sweeps above (tables and PNGs).
figures: paper-corridor paper-cartpole
figures-mujoco: paper-mujoco
