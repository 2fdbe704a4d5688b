# The peer benchmark: our PPO against Stable-Baselines3's at the same settings.
#
# Included from the top Makefile after mk/gym.mk, mk/atari.mk and mk/mujoco.mk (it reuses
# GYM_ROOT, GYM_PYTHON3 and their pinned versions, so both sides step the same gymnasium,
# MuJoCo and ALE). SB3 needs the real torch, which the gym venv deliberately lacks, so it gets a
# venv of its own, .build/peers-venv. PyPI's Linux torch wheel pulls its CUDA libraries as
# dependencies (a few GB); PyPI has no CPU-only build, and the bench runs torch on the CPU
# either way. Nothing here is committed output: the venv and the tables land in .build/.

PEERS_TORCH_VERSION ?= 2.16.0
PEERS_VENV := $(GYM_ROOT)/.build/peers-venv
PEERS_PY := $(PEERS_VENV)/bin/python
PEERS_STAMP := $(PEERS_VENV)/.sb3$(ATARI_SB3_VERSION)-torch$(PEERS_TORCH_VERSION)-gymnasium$(GYMNASIUM_VERSION)-mujoco$(MUJOCO_VERSION)-ale$(ATARI_ALE_PY_VERSION)
PEERS_OUT := $(GYM_ROOT)/.build/peers
# Alternating (ours, SB3) pairs per workload, the median of each side reported (empty: the
# driver's default, 2, or 1 with --quick).
PEERS_PAIRS ?=
# Extra flags of the driver, e.g. `PEERS_ARGS=--quick` (one tiny pair per workload) or
# `PEERS_ARGS='--only cartpole'`.
PEERS_ARGS ?=
# Our side: the release build's learner, or another binary to compare (`PEERS_LEARNER=FILE`).
PEERS_LEARNER ?= $(GYM_ROOT)/target/release/learner

.PHONY: peers-venv bench-peers

## peers-venv: .build/peers-venv with stable-baselines3, torch, gymnasium[mujoco], ale-py, OpenCV.
peers-venv: $(PEERS_STAMP)

$(PEERS_STAMP):
	test -x $(PEERS_PY) || $(GYM_PYTHON3) -m venv $(PEERS_VENV)
	$(PEERS_PY) -m pip install --quiet --disable-pip-version-check \
		stable-baselines3==$(ATARI_SB3_VERSION) torch==$(PEERS_TORCH_VERSION) \
		"gymnasium[mujoco]==$(GYMNASIUM_VERSION)" mujoco==$(MUJOCO_VERSION) numpy==$(GYM_NUMPY_VERSION) \
		ale-py==$(ATARI_ALE_PY_VERSION) opencv-python-headless==$(ATARI_OPENCV_VERSION)
	touch $@

## bench-peers: whole-process wall and CPU time of our PPO against SB3's PPO at identical
## settings (CartPole-v1 100k steps, BreakoutNoFrameskip-v4 20,480 steps, HalfCheetah-v5 50k
## steps), PEERS_PAIRS alternating pairs each, medians and SB3/ours into .build/peers/table.md
## and table.json. Not part of `make test`; about 25 minutes on 2 cores, plus the venv the first time.
bench-peers: build $(ATARI_STAMP) $(PEERS_STAMP)
	$(GYM_PYTHON3) $(GYM_ROOT)/tests/bench/peers/run.py --learner $(PEERS_LEARNER) \
		--sb3-python $(PEERS_PY) $(if $(PEERS_PAIRS),--pairs $(PEERS_PAIRS)) --out $(PEERS_OUT) $(PEERS_ARGS)
