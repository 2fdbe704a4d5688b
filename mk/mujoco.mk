# MuJoCo for the mujoco-rs environments.
#
# `make mujoco-setup` fetches the `mujoco` wheel from PyPI with pip, extracts its
# libmujoco.so into .build/mujoco/lib (plus the libmujoco.so symlink mujoco-rs links
# against), installs gymnasium[mujoco] into the gym venv, links the gymnasium wheel's MJCF
# assets to .build/mujoco/assets and writes the parity reference trajectories. Everything
# lands in .build/ (git-ignored); nothing downloaded is committed.
#
# Included after mk/gym.mk (it reuses GYM_ROOT, GYM_PY, GYM_STAMP and GYM_TESTDATA).
# `make MUJOCO=0 ...` builds and tests without MuJoCo (the `mujoco` cargo feature off).

MUJOCO ?= 1
MUJOCO_VERSION ?= 3.17.0
MUJOCO_DIR := $(abspath $(GYM_ROOT)/.build/mujoco)
MUJOCO_LIB_DIR := $(MUJOCO_DIR)/lib
MUJOCO_LIB := $(MUJOCO_LIB_DIR)/libmujoco.so.$(MUJOCO_VERSION)
MUJOCO_ASSETS_LINK := $(MUJOCO_DIR)/assets
MUJOCO_GYM_STAMP := $(GYM_VENV)/.gymnasium-mujoco-$(GYMNASIUM_VERSION)-$(MUJOCO_VERSION)
MUJOCO_REF := $(abspath $(GYM_TESTDATA)/mujoco_reference.json)

ifeq ($(MUJOCO),1)
# mujoco-rs links against this directory; build.rs scripts turn it into an rpath.
export MUJOCO_DYNAMIC_LINK_DIR := $(MUJOCO_LIB_DIR)
# Where the envs load their MJCF files at run time.
export SOAP_MUJOCO_ASSETS ?= $(MUJOCO_ASSETS_LINK)
# Where the parity test finds gymnasium's trajectories.
export SOAP_MUJOCO_REFERENCE ?= $(MUJOCO_REF)
MUJOCO_CARGO_FEATURES := --features soap-common/mujoco,soap-envs/mujoco,soap-proto/mujoco,soap-train/mujoco,soap-lab/mujoco,soap-learner/mujoco,soap-actor/mujoco,soap-tests/mujoco
MUJOCO_SETUP := mujoco-setup
# What a build needs: the library to link, the assets the binaries default to.
MUJOCO_BUILD_DEPS := mujoco-lib mujoco-gym
else
MUJOCO_CARGO_FEATURES :=
MUJOCO_SETUP :=
MUJOCO_BUILD_DEPS :=
endif

.PHONY: mujoco-setup mujoco-lib mujoco-gym mujoco-reference mujoco-clean

## mujoco-setup: libmujoco, gymnasium[mujoco], MJCF assets and reference trajectories.
mujoco-setup: mujoco-lib mujoco-gym mujoco-reference

## mujoco-lib: libmujoco.so.$(MUJOCO_VERSION) out of the PyPI wheel (pip download, no install).
mujoco-lib: $(MUJOCO_LIB)

$(MUJOCO_LIB): $(GYM_STAMP)
	rm -rf $(MUJOCO_DIR)/wheel && mkdir -p $(MUJOCO_DIR)/wheel $(MUJOCO_LIB_DIR)
	$(GYM_PY) -m pip download --quiet --disable-pip-version-check --no-deps \
		--only-binary=:all: --dest $(MUJOCO_DIR)/wheel mujoco==$(MUJOCO_VERSION)
	$(GYM_PY) -c "import glob, shutil, sys, zipfile; \
		whl = zipfile.ZipFile(glob.glob(sys.argv[1] + '/mujoco-*.whl')[0]); \
		src = whl.open('mujoco/libmujoco.so.' + sys.argv[2]); \
		shutil.copyfileobj(src, open(sys.argv[3], 'wb'))" \
		$(MUJOCO_DIR)/wheel $(MUJOCO_VERSION) $@.tmp
	mv $@.tmp $@
	ln -sf libmujoco.so.$(MUJOCO_VERSION) $(MUJOCO_LIB_DIR)/libmujoco.so

## mujoco-gym: gymnasium[mujoco] and mujoco into the gym venv, assets linked into .build/mujoco.
mujoco-gym: $(MUJOCO_GYM_STAMP)

$(MUJOCO_GYM_STAMP): $(GYM_STAMP)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check \
		"gymnasium[mujoco]==$(GYMNASIUM_VERSION)" mujoco==$(MUJOCO_VERSION)
	mkdir -p $(MUJOCO_DIR)
	ln -sfn "$$($(GYM_PY) -c 'import gymnasium.envs.mujoco as m, os; print(os.path.join(os.path.dirname(m.__file__), "assets"))')" $(MUJOCO_ASSETS_LINK)
	touch $@

## mujoco-reference: gymnasium's v5 trajectories for the mujoco_matches_gymnasium test.
mujoco-reference: $(MUJOCO_REF)

$(MUJOCO_REF): $(MUJOCO_GYM_STAMP) $(GYM_ROOT)/tests/gym/mujoco_reference.py
	mkdir -p $(GYM_TESTDATA)
	$(GYM_PY) $(GYM_ROOT)/tests/gym/mujoco_reference.py $@

## mujoco-clean: remove libmujoco, the assets link and the reference trajectories.
mujoco-clean:
	rm -rf $(MUJOCO_DIR) $(MUJOCO_REF)
