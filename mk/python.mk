# The Python package (python/, `soap_rl`) and what its tests need, pinned, in the project's venv
# (.build/venv):
#   - onnxruntime: runs the graphs `learner export` writes (the package's engine);
#   - safetensors: reads the reference trajectories `learner export --reference` writes
#     (tests/python/check_onnx.py).
# The package is reinstalled whenever one of its files changes.
#
# Included after mk/gym.mk (it reuses GYM_ROOT, GYM_PY and GYM_STAMP).

ONNXRUNTIME_VERSION ?= 1.31.1
SAFETENSORS_PY_VERSION ?= 0.8.0

PYTHON_PKG_FILES := $(GYM_ROOT)/python/pyproject.toml $(wildcard $(GYM_ROOT)/python/soap_rl/*.py)
PYTHON_DEPS_STAMP := $(GYM_VENV)/.python-deps-ort$(ONNXRUNTIME_VERSION)-st$(SAFETENSORS_PY_VERSION)
PYTHON_PKG_STAMP := $(GYM_VENV)/.python-package

.PHONY: python-package

## python-package: onnxruntime and the soap_rl package (python/) into .build/venv.
python-package: $(PYTHON_PKG_STAMP)

$(PYTHON_DEPS_STAMP): $(GYM_STAMP)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check \
		onnxruntime==$(ONNXRUNTIME_VERSION) safetensors==$(SAFETENSORS_PY_VERSION)
	touch $@

$(PYTHON_PKG_STAMP): $(PYTHON_DEPS_STAMP) $(PYTHON_PKG_FILES)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check --no-deps $(GYM_ROOT)/python
	touch $@
