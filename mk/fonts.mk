# A TrueType font for the text of the learning-curve PNGs (learner plot, learner sweep). The
# figures draw text with a font file found at run time (lab/src/plot/font.rs), first Debian's
# fonts-dejavu-core; without one they are still written, without text. `make setup` installs the
# package with apt when no DejaVu Sans is present and apt is there (CI runs as root); elsewhere it
# says what to install and goes on.

FONT_FILE ?= /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf

.PHONY: fonts

## fonts: DejaVu Sans for the figures' text (apt-get install fonts-dejavu-core when missing).
fonts:
	@if [ -f $(FONT_FILE) ] || [ -n "$$SOAP_PLOT_FONT" ]; then :; \
	elif command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  echo "installing fonts-dejavu-core for the figures' text"; \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq fonts-dejavu-core; } \
	    || echo "note: apt-get could not install fonts-dejavu-core: figures will have no text"; \
	else \
	  echo "note: no $(FONT_FILE): figures will have no text (install fonts-dejavu-core or set SOAP_PLOT_FONT=FILE.ttf)"; \
	fi
