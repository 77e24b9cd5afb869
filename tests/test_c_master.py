"""A plain C master (no Python) runs the FMI 2.0 FMUs and gets the same numbers as fmpy."""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmi_harness import Harness, unzip

MASTER_SOURCE = Path(__file__).resolve().parents[1] / "fmu_build" / "examples" / "fmi2_cosim_master.c"


@pytest.fixture(scope="module")
def master(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("master") / "fmi2_cosim_master"
    subprocess.run(["cc", "-std=c99", "-Wall", "-o", str(exe), str(MASTER_SOURCE), "-ldl"], check=True)
    return exe


def _valgrind():
    """The leak tests need valgrind, which the set-up installs (Makefile APT_PACKAGES): in CI
    (CI=true) its absence fails the test; elsewhere the test is skipped with the reason."""
    if shutil.which("valgrind") is None:
        reason = "valgrind is not installed (make system-deps installs it)"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)


def _binary(path: Path) -> tuple[Path, str, dict]:
    unzipped = unzip(path)
    md = read_model_description(str(unzipped))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so", md.guid, vr


def _run(master, so, guid, stop, step, outputs, *settings):
    done = subprocess.run([str(master), str(so), guid, "file:///tmp/", str(stop), str(step),
                           ",".join(map(str, outputs)), *settings], capture_output=True, text=True, check=True)
    return [float(line.split()[1]) for line in done.stdout.splitlines()]


def test_c_master_reproduces_fmpy_on_the_three_compartment_fmu(master, fmu):
    so, guid, vr = _binary(fmu("ThreeCompartment", 2))
    names = ["MA", "MF", "a", "b", "c"]
    from_c = _run(master, so, guid, 30.0, 0.1, [vr[n] for n in names], f"{vr['B']}=10")
    h = Harness(fmu("ThreeCompartment", 2), "CS")
    h.setup_and_init(tolerance=1e-10, stop=30.0)
    h.set_values(["B"], [10.0])
    h.fmu.exitInitializationMode()
    t = 0.0
    while t < 30.0 - 3e-11:
        step = min(0.1, 30.0 - t)
        h.step(t, step)
        t += step
    from_fmpy = h.get(*names)
    h.free()
    assert from_c == from_fmpy  # same binary, same steps: the same numbers to the last bit
    assert from_c[2] == pytest.approx(2286.342, abs=1e-3)


def test_c_master_gets_the_sanity_force_from_the_ding_fmu(master, fmu):
    so, guid, vr = _binary(fmu("DingForceFatigue", 2))
    (force,) = _run(master, so, guid, 0.4, 0.4, [vr["F"]])
    assert round(force, 2) == 292.57


def test_thousand_instantiate_free_cycles_leak_nothing(master, fmu):
    _valgrind()
    so, guid, _ = _binary(fmu("DingForceFatigue", 2))
    done = subprocess.run(["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                           "--error-exitcode=3", "-q", str(master), "--cycles", "1000", str(so), guid],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "cycles 1000"


def test_a_full_simulation_is_clean_under_valgrind(master, fmu):
    _valgrind()
    so, guid, vr = _binary(fmu("DingForceFatigue", 2))
    done = subprocess.run(["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                           "--error-exitcode=3", "-q", str(master), str(so), guid, "file:///tmp/", "0.4", "0.01",
                           str(vr["F"])], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
