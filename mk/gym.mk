# gymnasium reference data for the environment parity tests.
#
# Works both included from the top Makefile (`include mk/gym.mk`) and alone
# (`make -f mk/gym.mk gym-reference`): every path is relative to GYM_ROOT, the
# workspace root, derived from where this file lives. Nothing here is committed
# output: the venv and the JSON land in .build/ (git-ignored).

GYM_MK_DIR := $(dir $(lastword $(MAKEFILE_LIST)))
GYM_ROOT ?= $(patsubst %/,%,$(GYM_MK_DIR))/..

GYMNASIUM_VERSION ?= 1.4.0
GYM_NUMPY_VERSION ?= 2.4.6
GYM_PYTHON3 ?= python3

GYM_VENV := $(GYM_ROOT)/.build/venv
GYM_PY := $(GYM_VENV)/bin/python
GYM_STAMP := $(GYM_VENV)/.gymnasium-$(GYMNASIUM_VERSION)-numpy-$(GYM_NUMPY_VERSION)
GYM_TESTDATA := $(GYM_ROOT)/.build/testdata
GYM_CARTPOLE_REF := $(GYM_TESTDATA)/cartpole_reference.json

# The gymnasium bridge (`gym:ID` envs, cargo feature `gym`): pyo3 links the libpython of the
# venv's interpreter, and the binaries add the venv's site-packages to the embedded Python's
# sys.path. The env packages below are PyPI wheels (Box2D ships prebuilt, no swig needed);
# about 20 MB, well under a minute to install. `make GYM=0 ...` builds without the bridge.
GYM ?= 1
GYM_BOX2D_VERSION ?= 2.3.10
GYM_PYGAME_CE_VERSION ?= 2.5.8
GYM_POPGYM_VERSION ?= 1.0.7
GYM_MINIGRID_VERSION ?= 3.3.0
GYM_ENVS_STAMP := $(GYM_VENV)/.gym-envs-box2d$(GYM_BOX2D_VERSION)-popgym$(GYM_POPGYM_VERSION)-minigrid$(GYM_MINIGRID_VERSION)

ifeq ($(GYM),1)
export PYO3_PYTHON := $(abspath $(GYM_PY))
export SOAP_GYM_VENV := $(abspath $(GYM_VENV))
GYM_CARGO_FEATURES := --features soap-common/gym,soap-envs/gym,soap-proto/gym,soap-train/gym,soap-lab/gym,soap-learner/gym,soap-actor/gym,soap-tests/gym
# Atari (mk/atari.mk): ale-py and OpenCV for the bridge, the SB3 reference for its test.
GYM_SETUP := gym-envs atari-reference
GYM_BUILD_DEPS := $(GYM_STAMP)
else
GYM_CARGO_FEATURES :=
GYM_SETUP :=
GYM_BUILD_DEPS :=
endif

.PHONY: gym-venv gym-envs gym-reference gym-clean

## gym-venv: create .build/venv (if absent) with pinned gymnasium and numpy.
gym-venv: $(GYM_STAMP)

$(GYM_STAMP):
	test -x $(GYM_PY) || $(GYM_PYTHON3) -m venv $(GYM_VENV)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check \
		gymnasium==$(GYMNASIUM_VERSION) numpy==$(GYM_NUMPY_VERSION)
	touch $@

## gym-envs: the bridge's env packages in .build/venv: gymnasium[box2d] (LunarLander), popgym, minigrid.
gym-envs: $(GYM_ENVS_STAMP)

$(GYM_ENVS_STAMP): $(GYM_STAMP)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check \
		gymnasium[box2d]==$(GYMNASIUM_VERSION) box2d==$(GYM_BOX2D_VERSION) pygame-ce==$(GYM_PYGAME_CE_VERSION) \
		popgym==$(GYM_POPGYM_VERSION) minigrid==$(GYM_MINIGRID_VERSION)
	touch $@

## gym-reference: regenerate .build/testdata/cartpole_reference.json with gymnasium.
gym-reference: $(GYM_STAMP)
	mkdir -p $(GYM_TESTDATA)
	$(GYM_PY) $(GYM_ROOT)/tests/gym/cartpole_reference.py $(GYM_CARTPOLE_REF)

## gym-clean: remove the generated reference data (keeps the venv).
gym-clean:
	rm -f $(GYM_CARTPOLE_REF)
