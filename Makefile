# The two entry points of the README: `make demo` (main job) and `make test`.
# Both set up everything on a fresh machine: Debian packages, the venv, the Python packages.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Debian packages: a C compiler for the FMUs and the libraries Qt needs without a screen.
APT_PACKAGES := gcc libc6-dev libegl1 libgl1 libxkbcommon0 libfontconfig1 libglib2.0-0 libdbus-1-3 valgrind libicu72
# For looking at what the project produces (make look-tools): PDF pages as PNG, a real X display.
LOOK_PACKAGES := poppler-utils xvfb

.PHONY: demo test bench fmus system-deps look-tools clean

demo: $(STAMP)
	$(BIN)/fatigue-opt demo --out out/demo

test: $(STAMP)
	QT_QPA_PLATFORM=offscreen $(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python -m bench

fmus: $(STAMP)
	$(BIN)/fatigue-opt build

look-tools:
	$(MAKE) system-deps APT_PACKAGES="$(LOOK_PACKAGES)"

system-deps:
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages: $$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  $$SUDO apt-get install -y --no-install-recommends $$missing || \
	  { $$SUDO apt-get update && $$SUDO apt-get install -y --no-install-recommends $$missing; }; \
	fi

$(STAMP): pyproject.toml
	$(MAKE) system-deps
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

clean:
	rm -rf build out

mutants: $(STAMP)
	QT_QPA_PLATFORM=offscreen $(BIN)/python tests/mutants.py
