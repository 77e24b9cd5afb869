# The two entry points of the README: `make demo` (main job) and `make test`.
# Both set up everything on a fresh machine: Debian packages, the venv, the Python packages.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Debian packages: a C compiler for the FMUs and the libraries Qt needs without a screen,
QT_PACKAGES := libegl1 libgl1 libxkbcommon0 libfontconfig1 libglib2.0-0 libdbus-1-3
# those Qt's xcb platform plugin links against (ldd of PySide6's libqxcb.so and libQt6XcbQpa.so.6)
# for a window on an X display, and its Wayland plugin's client libraries,
XCB_PACKAGES := libx11-6 libx11-xcb1 libxcb1 libxcb-cursor0 libxcb-glx0 libxcb-icccm4 libxcb-image0 \
	libxcb-keysyms1 libxcb-randr0 libxcb-render0 libxcb-render-util0 libxcb-shape0 libxcb-shm0 libxcb-sync1 \
	libxcb-util1 libxcb-xfixes0 libxcb-xkb1 libxkbcommon-x11-0
WAYLAND_PACKAGES := libwayland-client0 libwayland-cursor0 libwayland-egl1
# and what the tests use: Xvfb, xwininfo, ImageMagick's import (the desktop tool on a real X
# server), valgrind (the FMUs' leak tests), libicu72 (OMSimulator, in the importer tests).
TEST_PACKAGES := xvfb x11-utils imagemagick valgrind libicu72
APT_PACKAGES := gcc libc6-dev $(QT_PACKAGES) $(XCB_PACKAGES) $(WAYLAND_PACKAGES) $(TEST_PACKAGES)
# For looking at what the project produces (make look-tools): PDF pages as PNG.
LOOK_PACKAGES := poppler-utils

.PHONY: demo test bench mutants fmus docs system-deps look-tools clean bytecode

# system-deps first also where the venv exists already: a package added here gets installed
demo: system-deps $(STAMP) bytecode
	$(BIN)/fatigue-opt demo --out out/demo

# the GUI tests run offscreen here; tests/test_gui_xserver.py runs them again on an Xvfb (xcb)
test: system-deps $(STAMP) bytecode
	QT_QPA_PLATFORM=offscreen $(BIN)/python -m pytest -q

# the API page (fatigue_opt.api, from its docstrings) into build/docs; -W error: a warning fails it
docs: $(STAMP)
	$(BIN)/python -W error -m pdoc --output-directory build/docs fatigue_opt.api

bench: $(STAMP) bytecode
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
	$(BIN)/pip install --quiet -e '.[test,docs]'
	touch $@

# The package's compiled bytecode, as pip writes it for a package it installs (an editable install
# leaves that to Python at the first import, which does not write it where PYTHONDONTWRITEBYTECODE
# is set, as on CI machines: each command then compiled fatigue_opt anew, about 0.25 s).
# compileall skips what is up to date; Python ignores a file's bytecode once its source changes.
bytecode: $(STAMP)
	$(BIN)/python -m compileall -q tools gui fmu_build

clean:
	rm -rf build out

mutants: $(STAMP)
	QT_QPA_PLATFORM=offscreen $(BIN)/python tests/mutants.py
