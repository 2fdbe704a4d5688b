# What `learner eval --video` needs, and its test:
#   - ffmpeg and ffprobe (encoding, frame counts) and libosmesa6 (a software OpenGL for MuJoCo's
#     offscreen renderer), from Debian's packages: installed with apt-get when missing and this
#     is root on a Debian-like machine; elsewhere a warning says what to install (the video
#     tests then report SKIP);
#   - PyOpenGL in the venv, through which MuJoCo's Python bindings reach OSMesa.
#
# Included after mk/gym.mk (it reuses GYM_PY and GYM_STAMP).

PYOPENGL_VERSION ?= 4.0.0
VIDEO_PY_STAMP := $(GYM_VENV)/.video-pyopengl$(PYOPENGL_VERSION)

.PHONY: video-tools

## video-tools: ffmpeg, ffprobe and libosmesa6 (Debian's packages), PyOpenGL into .build/venv.
video-tools: $(VIDEO_PY_STAMP)
	@if command -v ffmpeg >/dev/null 2>&1 && command -v ffprobe >/dev/null 2>&1 \
	    && ldconfig -p 2>/dev/null | grep -q libOSMesa; then \
	  :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "apt-get install ffmpeg libosmesa6"; \
	  apt-get update -qq >/dev/null && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends ffmpeg libosmesa6 >/dev/null; \
	else \
	  echo "WARNING: install Debian's ffmpeg and libosmesa6 packages for learner eval --video"; \
	fi

$(VIDEO_PY_STAMP): $(GYM_STAMP)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check PyOpenGL==$(PYOPENGL_VERSION)
	touch $@
