# candle's CUDA backend (ARCHITECTURE.md, "CUDA"): `learner --device cuda` trains the candle model
# on a GPU in a build with `--features cuda`. Not part of `make test`: the toolkit is about 3 GB
# and the machines the suite runs on have no GPU. `make check-cuda` proves the path builds:
# it installs the toolkit when nvcc is missing (Debian's nvidia-cuda-toolkit, from the non-free
# component, when apt is there and we are root), builds the learner with the feature into its
# own target directory, and runs it with --device cuda, which must either train (a machine with
# a GPU) or end with the driver's clear refusal (a machine without one).

# Kernels are compiled for this compute capability when no GPU is there to ask (8.0: A100 and
# later; set CUDA_COMPUTE_CAP=86, 89, ... to match your card).
CUDA_COMPUTE_CAP ?= 80
CUDA_TARGET_DIR := $(ROOT)/target/cuda
CUDA_LEARNER := $(CUDA_TARGET_DIR)/release/learner
CUDA_CHECK_DIR := $(ROOT)/.build/cuda-check

.PHONY: cuda-toolkit build-cuda check-cuda

## cuda-toolkit: nvcc, from Debian's nvidia-cuda-toolkit when it is missing.
cuda-toolkit:
	@if command -v nvcc >/dev/null 2>&1; then :; \
	elif command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  echo "installing nvidia-cuda-toolkit (Debian non-free; about 3 GB)"; \
	  . /etc/os-release; \
	  printf 'Types: deb\nURIs: http://deb.debian.org/debian\nSuites: %s %s-updates\nComponents: contrib non-free\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' \
	    "$$VERSION_CODENAME" "$$VERSION_CODENAME" > /etc/apt/sources.list.d/soap-cuda-nonfree.sources; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nvidia-cuda-toolkit; \
	else \
	  echo "error: no nvcc: install the CUDA toolkit (11.8 or later) and put nvcc on PATH" >&2; exit 1; \
	fi

## build-cuda: the learner with candle's CUDA backend, in target/cuda.
build-cuda: cuda-toolkit
	CUDA_COMPUTE_CAP=$(CUDA_COMPUTE_CAP) $(CARGO) build --release -p soap-learner --bin learner \
	  --features cuda --target-dir $(CUDA_TARGET_DIR)

## check-cuda: build it, then ask for the GPU: train on it, or be told clearly there is none.
check-cuda: build-cuda
	rm -rf $(CUDA_CHECK_DIR) && mkdir -p $(dir $(CUDA_CHECK_DIR))
	@if $(CUDA_LEARNER) --env corridor-l4 --algo soap --total-steps 2048 --set ppo.n_envs=2 \
	    --device cuda --quiet --run-dir $(CUDA_CHECK_DIR) > $(CUDA_CHECK_DIR).log 2>&1; then \
	  echo "check-cuda: trained on the GPU: $$(cat $(CUDA_CHECK_DIR)/summary.json)"; \
	elif grep -q "cannot open CUDA device 0" $(CUDA_CHECK_DIR).log; then \
	  echo "check-cuda: the CUDA build runs; this machine has no usable GPU:"; sed 's/^/  /' $(CUDA_CHECK_DIR).log; \
	else \
	  echo "check-cuda: unexpected failure:" >&2; cat $(CUDA_CHECK_DIR).log >&2; exit 1; \
	fi
