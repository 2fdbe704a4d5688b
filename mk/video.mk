# ffmpeg and ffprobe for `learner eval --video` (encoding) and its test (frame counts), from
# Debian's ffmpeg package. Installed with apt-get when missing and this is root on a Debian-like
# machine; elsewhere a warning says what to install (the video test then reports SKIP).

.PHONY: video-tools

## video-tools: ffmpeg and ffprobe (Debian's ffmpeg package) for `learner eval --video`.
video-tools:
	@if command -v ffmpeg >/dev/null 2>&1 && command -v ffprobe >/dev/null 2>&1; then \
	  :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "apt-get install ffmpeg"; \
	  apt-get update -qq >/dev/null && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null; \
	else \
	  echo "WARNING: ffmpeg/ffprobe not found: install Debian's ffmpeg package for learner eval --video"; \
	fi
