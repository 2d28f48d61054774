# The two commands (README.md):
#   make demo   install what is missing (Debian yade + liggghts, a virtualenv with the
#               package) and run the main job on configs/demo.yaml
#   make test   install what is missing, lint, run the test suite (real simulators)
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
OUT    ?= out/demo
SUDO    = $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: install system-packages venv demo test lint clean

install: system-packages venv

system-packages:
	@if command -v yade >/dev/null && command -v liggghts >/dev/null; then \
	  echo "yade and liggghts are installed"; \
	else \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq yade liggghts; \
	fi

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $@

venv: $(VENV)/.installed

JOBS   ?= 2

demo: install
	$(VENV)/bin/cohesion-study validate configs/demo.yaml
	$(VENV)/bin/cohesion-study run configs/demo.yaml --out $(OUT) --jobs $(JOBS) --report

lint: venv
	$(VENV)/bin/ruff check .

test: install lint
	$(VENV)/bin/pytest -q

clean:
	rm -rf $(VENV) out build *.egg-info
