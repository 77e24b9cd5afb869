"""Shared fixtures: the FMUs are built once per test session, from the Modelica sources."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))  # the tests' own helpers

MODELICA = ROOT / "modelica" / "MuscleFatigue"


def _end_start_processes():
    pulses = sys.modules.get("fatigue_opt.solvers.pulses")
    if pulses is not None:
        pulses.end_start_processes()


@pytest.fixture(autouse=True)
def _no_start_process_outlives_its_test():
    """The pulse multi-start keeps its start processes from one solve to the next (solvers/
    pulses.py): a test's monkeypatches would live on in them, and a session fixture's solve
    would leave them to the next test. Each test begins and ends without them."""
    _end_start_processes()
    yield
    _end_start_processes()


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A fresh build; or, with $FATIGUE_OPT_FMUS (make mutants shares one build), that
    directory, rebuilt there unless its stamp matches the sources and the compiler."""
    from fatigue_opt.build.build import build_package

    shared = os.environ.get("FATIGUE_OPT_FMUS")
    out = Path(shared) if shared else tmp_path_factory.mktemp("fmus")
    build_package(MODELICA, out, force=not shared)
    return out


@pytest.fixture(scope="session")
def fmu(fmu_dir):
    """fmu(identifier, version) -> path of the built FMU."""

    def path(identifier: str, version: int = 2) -> Path:
        p = fmu_dir / f"fmi{version}" / f"{identifier}.fmu"
        assert p.is_file(), f"{p} was not built"
        return p

    return path


@pytest.fixture(scope="session")
def thesis_run(fmu_dir, tmp_path_factory):
    """The thesis reproduction (ten objectives and the baseline), solved and certified once."""
    from fatigue_opt.studies.reproduce import reproduce_thesis

    return reproduce_thesis(tmp_path_factory.mktemp("thesis"), fmu_dir)


@pytest.fixture(scope="session")
def bakir_run(fmu_dir, tmp_path_factory):
    """The Bakir et al. reproduction (published trains and four optimized problems), once."""
    from fatigue_opt.studies.reproduce import reproduce_bakir

    return reproduce_bakir(tmp_path_factory.mktemp("bakir"), fmu_dir)


def ctrl_c_after_first_problem(*args: str) -> tuple[int, str, str]:
    """Run `fatigue-opt ARGS` (a thesis reproduction) and send SIGINT once its first problem,
    J1, is reported finished, as a user's Ctrl-C would; (exit code, stdout, stderr)."""
    import signal
    import subprocess
    import time

    process = subprocess.Popen([sys.executable, "-m", "fatigue_opt.cli", *args], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    for line in process.stdout:
        if line.startswith("[1/11] J1: J ="):
            break
        assert time.monotonic() < deadline
    process.send_signal(signal.SIGINT)
    rest, err = process.communicate(timeout=120)
    return process.returncode, rest, err
