# The two commands (README.md):
#   make demo   install what is missing (Debian yade + liggghts, a virtualenv with the
#               package and its runtime dependencies) and run the main job on
#               configs/demo.yaml
#   make test   install what is missing (also the test and documentation tools in the
#               virtualenv), lint, run the test suite (real simulators)
#   make docs   build the documentation site from docs/ into build/docs/ (Sphinx + MyST,
#               strictly: a warning, a broken link or a page outside the navigation fails)
#
# The package runs on Python >= 3.11: by default `python3` on PATH, which on Debian 12 is
# Debian's own /usr/bin/python3 (3.11); `make PYTHON=/path/to/python3.12` picks another.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
OUT    ?= out/demo
SUDO    = $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Every Debian package the commands need: the simulators (yade brings yade-batch) and
# python3-venv, without which Debian's python3 cannot create the virtualenv, and
# python3-numba, which compiles the contact kernels that run inside yade. Their Recommends
# are left out: 185 packages instead of 366 (ParaView, GDAL, ffmpeg's codecs, avahi-daemon,
# ModemManager...), none of which a run or a test uses.
APT_PACKAGES ?= yade liggghts python3-venv python3-numba
# What the virtualenv itself needs from apt: installed first, the rest while pip runs.
APT_FIRST ?= python3-venv
APT_LOG   ?= .apt-install.log

.PHONY: install install-dev system-packages venv demo test lint docs clean

# The Debian packages and the virtualenv side by side: the simulators (the long apt part,
# ~1 min on a fresh machine) install in the background while pip fills the virtualenv
# (~40 s; with the test and documentation tools for install-dev); their output goes to
# $(APT_LOG), shown if they fail.
install:
	@$(call APT_BESIDE,$(VENV)/.installed)

install-dev:
	@$(call APT_BESIDE,$(VENV)/.installed-dev)

# $(call APT_BESIDE,TARGET): the missing Debian packages (python3-venv first, the rest in
# the background) while make builds TARGET; fails if either does.
APT_BESIDE = missing="$$($(MISSING) $(APT_PACKAGES))"; \
	if [ -z "$$missing" ]; then \
	  echo "Debian packages installed: $(APT_PACKAGES)"; \
	  exec $(MAKE) --no-print-directory $(1); \
	fi; \
	echo "installing:" $$missing; \
	$(SUDO) apt-get update -qq || exit 1; \
	first="$$($(MISSING) $(APT_FIRST))"; \
	if [ -n "$$first" ]; then $(APT_INSTALL) $$first || exit 1; fi; \
	rest="$$($(MISSING) $(APT_PACKAGES))"; \
	echo "apt-get install" $$rest "in the background (log: $(APT_LOG))"; \
	$(APT_INSTALL) $$rest < /dev/null > $(APT_LOG) 2>&1 & apt=$$!; \
	$(MAKE) --no-print-directory $(1); venv=$$?; \
	wait $$apt; status=$$?; \
	if [ $$status -ne 0 ]; then cat $(APT_LOG); echo "apt-get install" $$rest "failed"; exit $$status; fi; \
	echo "installed:" $$rest; rm -f $(APT_LOG); exit $$venv

# the packages of the list that dpkg does not have installed
MISSING     = sh -c 'for p; do dpkg-query -W -f="\$${Status}" $$p 2>/dev/null | grep -q "ok installed" || echo $$p; done' -
APT_INSTALL = $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends

# the Debian packages alone (one apt-get install)
system-packages:
	@missing="$$($(MISSING) $(APT_PACKAGES))"; \
	if [ -z "$$missing" ]; then \
	  echo "Debian packages installed: $(APT_PACKAGES)"; \
	else \
	  echo "installing:" $$missing; \
	  $(SUDO) apt-get update -qq && $(APT_INSTALL) $$missing; \
	fi

$(VENV)/.installed: pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || { \
	  echo "$(PYTHON) is Python < 3.11; run make PYTHON=/path/to/python3.11 (or newer)"; \
	  exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e .
	touch $@

# the tests' and the documentation site's tools (pytest, ruff, numba, Sphinx + MyST)
$(VENV)/.installed-dev: $(VENV)/.installed
	$(PY) -m pip install -q -e '.[test,docs]'
	touch $@

venv: system-packages $(VENV)/.installed

JOBS   ?= 2

demo: install
	$(VENV)/bin/cohesion-study validate configs/demo.yaml
	$(VENV)/bin/cohesion-study run configs/demo.yaml --out $(OUT) --jobs $(JOBS) --report

lint: install-dev
	$(VENV)/bin/ruff check .

# The tests run on every core: each test file on one worker (its module fixtures, the real
# simulator runs they share, stay in one process).
TEST_WORKERS ?= $(shell nproc 2>/dev/null || echo 2)

test: install-dev lint
	$(VENV)/bin/pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15

docs: install-dev
	$(VENV)/bin/sphinx-build -W --keep-going -n -q -b html docs build/docs

clean:
	rm -rf $(VENV) out build *.egg-info
