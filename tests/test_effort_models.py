"""Effort problems on the models other than ThreeCompartment (XiaFreyLaw, VeltinkRiener): a Mayer
objective on their running integrals, solved, certified, and checked against a scipy integration
of the papers' equations written here; and pulse problems on Marion2013 (a Real input F_load)
and Marion2009 (a knee angle set in the problem file)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fatigue_opt import paths
from fatigue_opt.api import solve, solve_and_certify
from fatigue_opt.certify import certify_result
from fatigue_opt.problems import ProblemError, load_problem, problem_from_dict
from fatigue_opt.results import solution_to_dict

GRADIENT = "averaged Hamiltonian gradient (eq. 18)"


def xia_rhs(TL, F=0.00912, R=0.00094, LD=10.0, LR=10.0):
    """Xia and Frey-Law (2008), states MA, MF, MR, a = int MA, b = int MF."""
    def f(t, x):
        MA, MF, MR = x[:3]
        if MA < TL and MR > TL - MA:
            C = LD * (TL - MA)
        elif MA < TL:
            C = LD * MR
        else:
            C = LR * (TL - MA)
        return [C - F * MA, F * MA - R * MF, -C + R * MF, MA, MF]
    return f, [0.0, 0.0, 100.0, 0.0, 0.0]


def veltink_rhs(I, Ith=0.020, Isat=0.060, Ta=0.26, mu_min=0.2, T_fat=30.0, T_rec=50.0):
    """Veltink et al. (1992) with Riener and Veltink (1998): states a, mu, int a*mu, int I^2."""
    def f(t, x):
        a, mu = x[:2]
        u = min(max((I - Ith) / (Isat - Ith), 0.0), 1.0)
        return [(u - a) / Ta, (mu_min - mu) * a / T_fat + (1 - mu) * (1 - a) / T_rec, a * mu, I ** 2]
    return f, [0.0, 1.0, 0.0, 0.0]


def reference_objective(rhs, problem, u, weights):
    """w . x(T) of the piecewise-constant control u, by scipy's Radau interval after interval."""
    edges = problem.interval_edges()
    x = None
    for k, value in enumerate(u):
        f, x0 = rhs(value)
        x = x0 if x is None else x
        x = solve_ivp(f, (edges[k], edges[k + 1]), x, method="Radau", rtol=1e-11, atol=1e-11).y[:, -1]
    return float(np.dot(weights, x))


CASES = {
    # file, second start, scipy model, weights on the reference's states
    "xia_load": (10.0, xia_rhs, [0, 0, 0, 1.0, -1.0]),
    "veltink_current": (0.03, veltink_rhs, [0, 0, 1.0, -100.0]),
}


@pytest.fixture(scope="module")
def runs(fmu_dir):
    out = {}
    for name, (second, _, _) in CASES.items():
        problem = load_problem(paths.PROBLEMS / f"{name}.toml")
        first = solve_and_certify(problem, fmu_dir)
        other = solve(dataclasses.replace(problem, initial=second), fmu_dir)
        out[name] = problem, first, other
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_optimum_certified_and_reached_from_two_starts(runs, name):
    problem, (solution, data), other = runs[name]
    assert data["status"] == "converged"
    assert data["certificate"]["verdict"] == "holds"
    assert other.objective == pytest.approx(solution.objective, rel=1e-6)
    scale = max(abs(problem.lower or 0.0), abs(problem.upper))
    assert np.max(np.abs(np.subtract(other.control["value"], solution.control["value"]))) < 1e-6 * scale


@pytest.mark.parametrize("name", list(CASES))
def test_objective_agrees_with_scipy(runs, name):
    problem, (solution, _), _ = runs[name]
    _, rhs, weights = CASES[name]
    reference = reference_objective(rhs, problem, solution.control["value"], weights)
    assert solution.objective == pytest.approx(reference, rel=1e-7)


@pytest.mark.parametrize("name", list(CASES))
def test_rejects_an_optimum_perturbed_by_one_percent(runs, fmu_dir, name):
    problem, (solution, data), _ = runs[name]
    # 0.99: Xia's optimum sits on its bounds (0 and 50 % MVC); 1.01 would leave them
    perturbed = solve(problem, fmu_dir, strategy=np.array(data["control"]["value"]) * 0.99)
    certificate = certify_result(solution_to_dict(perturbed), fmu_dir)
    assert certificate["verdict"] == "fails"
    assert GRADIENT in [c["name"] for c in certificate["conditions"] if c["verdict"] == "fails"]
    assert perturbed.objective < solution.objective


def test_control_bounds_default_to_the_modelica_min_max():
    problem = problem_from_dict({"model": {"name": "XiaFreyLaw"}, "objective": {"weights": {"a": 1.0}}})
    assert (problem.lower, problem.upper) == (0.0, 100.0)
    with pytest.raises(ProblemError, match=r"\[control\] upper: expected a value <= 100"):
        problem_from_dict({"model": {"name": "XiaFreyLaw"}, "control": {"upper": 120.0},
                           "objective": {"weights": {"a": 1.0}}})
    with pytest.raises(ProblemError, match=r"\[objective.weights\] TL2: unknown name; expected one of MA, MF"):
        problem_from_dict({"model": {"name": "XiaFreyLaw"}, "objective": {"weights": {"TL2": 1.0}}})


def test_marion2013_pulse_times_solved_and_certified(fmu_dir):
    problem = load_problem(paths.PROBLEMS / "marion2013_times.toml")
    solution, data = solve_and_certify(problem, fmu_dir)
    assert data["status"] == "converged"
    assert data["certificate"]["verdict"] == "holds"
    # the optimum extends the knee further at T (a smaller theta) than the even train the starts include
    even = solve(problem, fmu_dir, strategy=(problem.start_times(), problem.start_amplitudes()))
    assert solution.objective > even.objective


def _two_starts_certified(problem, fmu_dir):
    """The problem on its first two starts: both reach the optimum to 1e-6, and it certifies."""
    problem = dataclasses.replace(problem, solver=dataclasses.replace(problem.solver, starts=2))
    solution, data = solve_and_certify(problem, fmu_dir)
    starts = data["solver"]["start_objectives"]
    assert len(starts) == 2 and abs(starts[0] - starts[1]) <= 1e-6 * abs(solution.objective)
    assert data["certificate"]["verdict"] == "holds", data["certificate"]["conditions"]
    return problem, solution, data


def _moved_train_is_refused(problem, fmu_dir, solution, data, moved):
    """The optimum's train with times `moved`: worse, and refused by KKT stationarity."""
    _, off = solve_and_certify(problem, fmu_dir, strategy=(moved, data["pulses"]["amplitudes"]))
    failed = [c["name"] for c in off["certificate"]["conditions"] if c["verdict"] == "fails"]
    assert off["certificate"]["verdict"] == "fails" and any(n.startswith("KKT stationarity") for n in failed), failed
    assert off["objective"] < solution.objective


def test_marion2013_optimum_reached_by_two_starts_is_certified_and_a_perturbation_is_not(fmu_dir):
    """The first two starts of marion2013_times reach the same optimum to 1e-6 (the later starts
    of the file's six find a second, lower local optimum, J = -1.25533 against -1.25354); moving
    pulse 4 1 % earlier (off its active gap to pulse 5, into the free interior) is refused."""
    problem, solution, data = _two_starts_certified(load_problem(paths.PROBLEMS / "marion2013_times.toml"), fmu_dir)
    moved = np.array(data["pulses"]["times"])
    moved[3] *= 0.99
    assert np.diff(moved).min() >= problem.min_interval - 1e-12  # still feasible: only optimality breaks
    _moved_train_is_refused(problem, fmu_dir, solution, data, moved)


def test_marion2009_optimum_reached_by_two_starts_is_certified_and_a_perturbation_is_not(fmu_dir):
    """marion2009_times (Marion2009 at a 60 deg knee angle, a [model.parameters] override): two
    starts to the same optimum to 1e-6, certified; pulse 2 1 % earlier (its gaps inactive) refused."""
    problem = load_problem(paths.PROBLEMS / "marion2009_times.toml")
    assert problem.parameters == {"theta": pytest.approx(np.pi / 3)}
    problem, solution, data = _two_starts_certified(problem, fmu_dir)
    moved = np.array(data["pulses"]["times"])
    moved[1] *= 0.99
    assert np.diff(moved).min() > problem.min_interval
    _moved_train_is_refused(problem, fmu_dir, solution, data, moved)


def test_cli_solves_checks_and_reports(fmu_dir, tmp_path):
    import json
    import subprocess
    import sys

    from pypdf import PdfReader

    from fatigue_opt.modelica import declaration

    cli = [sys.executable, "-m", "fatigue_opt.cli", "--fmu-dir", str(fmu_dir)]
    problem = paths.PROBLEMS / "veltink_current.toml"
    done = subprocess.run([*cli, "solve", str(problem), "--out", str(tmp_path), "--report", str(tmp_path / "r.pdf")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    checked = subprocess.run([*cli, "check", str(tmp_path / "result.json")], capture_output=True, text=True)
    assert checked.returncode == 0, checked.stderr
    data = json.loads((tmp_path / "result.json").read_text())
    assert data["certificate"]["verdict"] == "holds"
    # the report follows the declaration: the control, each declared state objective at T, J
    text = " ".join(" ".join(page.extract_text().split()) for page in PdfReader(tmp_path / "r.pdf").pages)
    declared = declaration("VeltinkRiener")
    assert f"{declared.controls[0]} peaks at" in text and f"J = {data['objective']:.8g}" in text
    for name in (o for o in declared.objectives if o in declared.states):
        assert f"{name}(T) ({declared.unit(name) or '1'})" in text, name
    assert "brain effort" not in text and "a/(b·c)" not in text  # nothing of ThreeCompartment's report
