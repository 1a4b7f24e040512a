# Set-up and the two entry points. `make demo` and `make test` each do all set-up on a fresh
# machine: Debian's graphviz (for diagram pictures) when `dot` is missing, a virtual environment
# in .venv, and the project with its dev and cluster (Ray) extras (torch/torchvision pinned in
# pyproject.toml to the pair that installs from this machine's disk).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup demo test lab clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@command -v dot >/dev/null 2>&1 || { echo "installing graphviz (apt)"; \
	  $(SUDO) apt-get update -qq && $(SUDO) DEBIAN_FRONTEND=noninteractive apt-get install -y -qq graphviz >/dev/null; }
	@[ -x $(BIN)/python ] || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,cluster]'
	@touch $(STAMP)

demo: setup
	$(BIN)/drake-crack inspect --out runs/demo --overwrite

test: setup
	$(BIN)/python -m pytest

# JupyterLab on this machine only (localhost), in notebooks/, on the project's environment.
lab: setup
	$(BIN)/jupyter lab --ServerApp.ip=localhost --ServerApp.root_dir=notebooks --no-browser

clean:
	rm -rf runs .pytest_cache
