"""`fatigue-opt check` cannot be fooled: infeasible strategies, tampered numbers, foreign FMUs
and unfinished solves fail (exit 1); broken files exit 2 with one line; honest results pass."""
from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from fatigue_opt import paths
from fatigue_opt.api import solve, solve_to
from fatigue_opt.cli import main
from fatigue_opt.problems import load_problem
from fatigue_opt.results import solution_to_dict, write_result


def problem(name: str):
    return load_problem(paths.PROBLEMS / f"{name}.toml")


@pytest.fixture(scope="module")
def j1(fmu_dir, tmp_path_factory) -> dict:
    return solve_to(problem("j1"), tmp_path_factory.mktemp("j1"), fmu_dir)[1]


@pytest.fixture(scope="module")
def bakir_times(fmu_dir, tmp_path_factory) -> dict:
    return solve_to(problem("bakir_times"), tmp_path_factory.mktemp("bakir_times"), fmu_dir)[1]


def evaluated(name: str, strategy, fmu_dir) -> dict:
    """The honest result of `strategy` on a shipped problem: every number is the FMU's own."""
    return solution_to_dict(solve(problem(name), fmu_dir, strategy=strategy))


def check(data: dict, tmp_path, fmu_dir, capsys) -> tuple[int, str, str]:
    path = write_result(data, tmp_path / "attack")
    capsys.readouterr()
    code = main(["--fmu-dir", str(fmu_dir), "check", str(path), "--no-write"])
    out, err = capsys.readouterr()
    return code, out, err


def failing(out: str) -> list[str]:
    return [line.split("] ", 1)[1].split(":")[0] for line in out.splitlines() if "[FAIL]" in line]


def test_honest_results_of_shipped_problems_certify(j1, bakir_times, tmp_path, fmu_dir, capsys):
    for data in (j1, bakir_times):
        code, out, err = check(data, tmp_path, fmu_dir, capsys)
        assert code == 0, out + err
        assert "HOLDS" in out


# ----------------------------------------------------------------------------------------
# feasibility


def test_effort_below_the_lower_bound_fails(tmp_path, fmu_dir, capsys):
    """J3 with lower = 0 and B = -1 everywhere: J is huge (2.1e13), the strategy infeasible."""
    data = evaluated("j3", np.full(300, -1.0), fmu_dir)
    assert data["objective"] > 1e12
    code, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1
    assert failing(out) == ["effort within the bounds"]
    assert "residual 1.000e+00" in out and "B = -1" in out
    assert "eq. 18" not in out  # no optimality condition off the feasible set


def test_effort_other_than_the_fixed_one_fails(tmp_path, fmu_dir, capsys):
    data = evaluated("thesis_baseline", np.full(300, 9.0), fmu_dir)
    code, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failing(out) == ["effort as the problem fixes it"]


def test_pulse_gaps_below_min_interval_fail(tmp_path, fmu_dir, capsys):
    data = evaluated("bakir_times", ([0.005 * i for i in range(8)], [1.0] * 8), fmu_dir)
    code, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failing(out) == ["interpulse gaps >= min_interval"]
    assert "residual 5.000e-03" in out and "0.005 s apart, min_interval 0.01 s" in out


def test_a_gap_short_of_min_interval_by_1_5x_the_tolerance_fails(tmp_path, fmu_dir, capsys):
    """Gaps are checked to 1e-10 s (SLSQP meets active gaps to 8e-15 s): a gap 1.5e-10 s short of
    min_interval = 10 ms is a violation, and no optimality condition is run."""
    times = [0.0, 0.01 - 1.5e-10, 0.10, 0.15, 0.20, 0.30, 0.35, 0.38]
    code, out, _ = check(evaluated("bakir_times", (times, [1.0] * 8), fmu_dir), tmp_path, fmu_dir, capsys)
    assert code == 1 and failing(out) == ["interpulse gaps >= min_interval"]
    assert "residual 1.500e-10" in out and "pulses 1 and 2" in out


def test_last_gap_to_the_end_is_a_constraint(tmp_path, fmu_dir, capsys):
    times = [0.0, 0.05, 0.10, 0.15, 0.20, 0.30, 0.35, 0.395]  # 5 ms before T = 0.4 s
    code, out, _ = check(evaluated("bakir_times", (times, [1.0] * 8), fmu_dir), tmp_path, fmu_dir, capsys)
    assert code == 1 and "pulse 8 and T" in out


def test_first_pulse_away_from_zero_fails(tmp_path, fmu_dir, capsys):
    times = [0.001, 0.05, 0.10, 0.15, 0.20, 0.30, 0.35, 0.38]
    code, out, _ = check(evaluated("bakir_times", (times, [1.0] * 8), fmu_dir), tmp_path, fmu_dir, capsys)
    assert code == 1 and failing(out) == ["first pulse at t = 0"]


def test_pulse_times_other_than_the_fixed_ones_fail(tmp_path, fmu_dir, capsys):
    """bakir_amplitudes fixes the times; a feasible train at other times is not its result."""
    times = [0.0, 0.04, 0.10, 0.15, 0.20, 0.30, 0.35, 0.38]
    data = evaluated("bakir_amplitudes", (times, [1.0] * 8), fmu_dir)
    code, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failing(out) == ["pulse times as the problem fixes them"]


# ----------------------------------------------------------------------------------------
# outputs, status and provenance


def scale(column: str, factor: float):
    def damage(d):
        d["trajectory"][column] = [v * factor for v in d["trajectory"][column]]
    return damage


@pytest.mark.parametrize("damage,condition", [
    (scale("MA", 1.5), "trajectory reproduced"),
    (scale("Muc", 1.001), "trajectory reproduced"),
    # 10x the agreement tolerance (1e3 x solver tolerance 1e-10 = 1e-7), 1000x the honest agreement (1e-9)
    (scale("MA", 1 + 1e-6), "trajectory reproduced"),
    (lambda d: d["final_state"].update(MA=d["final_state"]["MA"] * 1.5), "final state reproduced"),
    (lambda d: d["metrics"].update(a=d["metrics"]["a"] * 1.5), "metrics reproduced"),
    (lambda d: d["metrics"]["trapezoid"].update(b=d["metrics"]["trapezoid"]["b"] + 1.0), "metrics reproduced"),
    (lambda d: d.update(objective=d["objective"] * 1.001), "objective reproduced"),
    (lambda d: d["solver"].update(fmu_sha256="0" * 64), "FMU is a build of this project"),
    (lambda d: d.update(status="failed"), "the solve finished"),
    (lambda d: d.update(status="max_iterations"), "the solve finished"),
    (lambda d: d["units"].update(MA="N"), "units as the model declares them"),
])
def test_tampered_effort_results_fail(j1, tmp_path, fmu_dir, capsys, damage, condition):
    data = copy.deepcopy(j1)
    damage(data)
    code, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and condition in failing(out), out


@pytest.mark.parametrize("damage,condition", [
    (scale("F", 1.5), "trajectory reproduced"),
    (scale("Es", 1.01), "trajectory reproduced"),
    (lambda d: d["final_state"].update(A=d["final_state"]["A"] + 1.0), "final state reproduced"),
    (lambda d: d.update(objective=d["objective"] + 0.01), "objective reproduced"),
    (lambda d: d["units"].update(F="kN"), "units as the model declares them"),  # an outside review's
    (lambda d: d["units"].update(time="ms"), "units as the model declares them"),
    (lambda d: d["units"].pop("F"), "units as the model declares them"),  # F shown without a unit
])
def test_tampered_pulse_results_fail(bakir_times, tmp_path, fmu_dir, capsys, damage, condition):
    data = copy.deepcopy(bakir_times)
    damage(data)
    code, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and condition in failing(out), out


def test_check_never_opens_the_fmu_the_result_names(bakir_times, tmp_path, fmu_dir, capsys, monkeypatch):
    """solver.fmu is only a record: a foreign file there is not loaded (the pulse check opens
    the project's FMU for its finite differences)."""
    import fatigue_opt.fmu_driver as driver

    opened = []
    original = driver.FmuFile.__init__

    def record(self, path):
        opened.append(str(path))
        original(self, path)

    monkeypatch.setattr(driver.FmuFile, "__init__", record)
    foreign = tmp_path / "evil.fmu"
    foreign.write_text("not a zip: a shared library could be here")
    for fmu in (foreign, paths.fmu_path("ThreeCompartment", fmu_dir)):
        data = copy.deepcopy(bakir_times)
        data["solver"]["fmu"] = str(fmu)
        code, out, err = check(data, tmp_path, fmu_dir, capsys)
        assert code == 0, out + err
    assert opened and set(opened) == {str(paths.fmu_path("DingForceFatigue", fmu_dir))}


def test_a_result_from_another_models_fmu_fails(bakir_times, tmp_path, fmu_dir, capsys):
    from fatigue_opt.fmu_driver import sha256

    data = copy.deepcopy(bakir_times)
    data["solver"]["fmu_sha256"] = sha256(paths.fmu_path("ThreeCompartment", fmu_dir))
    code, out, _ = check(data, tmp_path, fmu_dir, capsys)
    assert code == 1 and failing(out) == ["FMU is a build of this project"]
    assert "FMU not a build of this project" in out
    assert "costate gradient = FMU finite differences: residual" in out  # the symbolic checks still ran


def test_check_fmu_dir_option_selects_the_project_build(j1, tmp_path, fmu_dir, capsys):
    import shutil
    import zipfile

    path = write_result(j1, tmp_path / "r")
    capsys.readouterr()
    # the check's own --fmu-dir wins over the top-level one
    assert main(["--fmu-dir", str(tmp_path / "unused"), "check", str(path), "--no-write",
                 "--fmu-dir", str(fmu_dir)]) == 0
    other = tmp_path / "other_build"
    shutil.copytree(fmu_dir, other)
    with zipfile.ZipFile(paths.fmu_path("ThreeCompartment", other), "a") as fmu:
        fmu.writestr("extra.txt", "a changed FMU has another SHA-256")
    capsys.readouterr()
    assert main(["check", str(path), "--no-write", "--fmu-dir", str(other)]) == 1
    assert "FMU not a build of this project" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------
# broken files: exit 2, one line


@pytest.mark.parametrize("which,damage,expected", [
    ("j1", lambda d: d.update(final_state=list(d["final_state"].values())), "final_state: expected an object"),
    ("j1", lambda d: d["final_state"].pop("MA"), "final_state has"),
    ("j1", lambda d: d["metrics"].pop("a"), "metrics has keys"),
    ("j1", lambda d: d["solver"].pop("fmu_sha256"), "solver.fmu_sha256: expected"),
    ("j1", lambda d: d.update(status="done"), "status is 'done'"),
    ("j1", lambda d: d["control"]["time"].__setitem__(1, 0.2), "control time[1] = 0.2"),
    ("j1", lambda d: d["trajectory"].update(X=d["trajectory"]["MA"]), "'X' is not a variable"),
    ("bakir_times", lambda d: d["pulses"]["amplitudes"].__setitem__(3, 1.5),
     "eta[4] = 1.5 is outside the domain [0.0, 1.0]"),
    ("bakir_times", lambda d: d["pulses"]["times"].__setitem__(3, 0.01), "must not decrease"),
    ("bakir_times", lambda d: d["pulses"]["times"].__setitem__(0, -0.01), "t_pulse[1] = -0.01 is outside"),
    ("bakir_times", lambda d: d["pulses"].update(times=None), "needs pulses.times"),
    ("j1", lambda d: d.update(units=list(d["units"])), "units: expected an object"),  # a traceback before
    ("j1", lambda d: d["units"].update(MA=1), "units: expected an object"),
])
def test_broken_results_exit_2_with_one_line(j1, bakir_times, tmp_path, fmu_dir, capsys, which, damage, expected):
    data = copy.deepcopy(j1 if which == "j1" else bakir_times)
    damage(data)
    path = tmp_path / "result.json"
    path.write_text(json.dumps(data))
    capsys.readouterr()
    code = main(["--fmu-dir", str(fmu_dir), "check", str(path), "--no-write"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and expected in err, err


def test_a_control_the_integrator_cannot_follow_exits_2(j1, tmp_path, fmu_dir):
    data = copy.deepcopy(j1)
    data["control"]["value"][5] = 1e300
    path = tmp_path / "result.json"
    path.write_text(json.dumps(data))
    done = subprocess.run([sys.executable, "-m", "fatigue_opt.cli", "--fmu-dir", str(fmu_dir), "check", str(path),
                           "--no-write"], capture_output=True, text=True)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.count("\n") == 1 and "the strategy cannot be simulated" in done.stderr
    assert "Traceback" not in done.stderr
