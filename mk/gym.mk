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

.PHONY: gym-venv gym-reference gym-clean

## gym-venv: create .build/venv (if absent) with pinned gymnasium and numpy.
gym-venv: $(GYM_STAMP)

$(GYM_STAMP):
	test -x $(GYM_PY) || $(GYM_PYTHON3) -m venv $(GYM_VENV)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check \
		gymnasium==$(GYMNASIUM_VERSION) numpy==$(GYM_NUMPY_VERSION)
	touch $@

## gym-reference: regenerate .build/testdata/cartpole_reference.json with gymnasium.
gym-reference: $(GYM_STAMP)
	mkdir -p $(GYM_TESTDATA)
	$(GYM_PY) $(GYM_ROOT)/tests/gym/cartpole_reference.py $(GYM_CARTPOLE_REF)

## gym-clean: remove the generated reference data (keeps the venv).
gym-clean:
	rm -f $(GYM_CARTPOLE_REF)
