# Atari (ALE) envs for the gymnasium bridge, and the reference data of their parity test.
#
# Included from the top Makefile after mk/gym.mk (it reuses GYM_ROOT, GYM_PY, GYM_VENV,
# GYM_STAMP and GYM_TESTDATA). Nothing here is committed output: the packages go into
# .build/venv and the reference into .build/testdata/ (both git-ignored).
#
# - ale-py: the Arcade Learning Environment with its ROMs (the wheel ships them), registering
#   the `BreakoutNoFrameskip-v4` / `ALE/Pong-v5` ids with gymnasium.
# - opencv-python-headless: the grayscale and INTER_AREA resize of the bridge's Atari
#   preprocessing (python/soap_rl/atari.py), as SB3 does them.
# - stable-baselines3 (--no-deps) and cloudpickle: ONLY for tests/gym/atari_reference.py, which
#   runs SB3's own Atari wrappers to produce the reference. SB3's dependencies include torch
#   (gigabytes with its CUDA wheels); the generator stubs torch out instead (see its
#   docstring), and nothing at training time imports SB3.

ATARI_ALE_PY_VERSION ?= 0.12.1
ATARI_OPENCV_VERSION ?= 5.1.0.95
ATARI_SB3_VERSION ?= 2.9.2
ATARI_CLOUDPICKLE_VERSION ?= 3.1.3

ATARI_STAMP := $(GYM_VENV)/.atari-ale$(ATARI_ALE_PY_VERSION)-cv$(ATARI_OPENCV_VERSION)-sb3$(ATARI_SB3_VERSION)
ATARI_REF := $(GYM_TESTDATA)/atari_reference.json

.PHONY: atari-envs atari-reference atari-clean

## atari-envs: ale-py, OpenCV and (for the reference only) SB3 without its dependencies.
atari-envs: $(ATARI_STAMP)

$(ATARI_STAMP): $(GYM_STAMP)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check \
		ale-py==$(ATARI_ALE_PY_VERSION) opencv-python-headless==$(ATARI_OPENCV_VERSION) \
		cloudpickle==$(ATARI_CLOUDPICKLE_VERSION)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check --no-deps \
		stable-baselines3==$(ATARI_SB3_VERSION)
	touch $@

## atari-reference: .build/testdata/atari_reference.json and its raw frame files, from SB3's
## AtariWrapper + VecFrameStack(4) + VecTransposeImage (about 17 MB, a few seconds).
atari-reference: $(ATARI_REF)

$(ATARI_REF): $(ATARI_STAMP) $(GYM_ROOT)/tests/gym/atari_reference.py
	mkdir -p $(GYM_TESTDATA)
	$(GYM_PY) $(GYM_ROOT)/tests/gym/atari_reference.py $(GYM_TESTDATA)

## atari-clean: remove the generated Atari reference (keeps the venv).
atari-clean:
	rm -f $(ATARI_REF) $(GYM_TESTDATA)/atari_*.u8
