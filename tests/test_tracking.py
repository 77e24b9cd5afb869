"""Force tracking and charge in pulse problems ([objective_pulses.tracking], [.charge]): J =
w . x(T) - weight * int (F - target)^2 dt over a window - price * sum_i (charge of pulse i).
The value and the adjoint gradient against an independent scipy integration of the Ding 2003
equations (reference_models) with its own quadrature; the examples' optima reached by two
starts, certified, and refused 1 % off."""
from __future__ import annotations

import tomllib
from dataclasses import replace

import numpy as np
import pytest

import reference_models as ref
from fatigue_opt import api, paths
from fatigue_opt.certify.pulses import train_gradient
from fatigue_opt.certify.symbolic import symbolic_model
from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.problems import ProblemError, load_problem, problem_from_dict, problem_to_dict
from fatigue_opt.solvers.pulse_gradient import TrainGradient
from fatigue_opt.solvers.pulses import PulseShooting

STEP = 1e-5  # s and 1: central differences of the reference
TIMES = np.array([0.0, 0.04, 0.09, 0.15, 0.2, 0.26, 0.31, 0.36])  # s
AMPLITUDES = np.array([0.9, 0.35, 0.6, 0.8, 0.3, 0.5, 0.7, 0.45])


def _reference_objective(times, amps, problem) -> float:
    """-weight * int (F - target)^2 dt: 16-point Gauss-Legendre on pieces of at most 2 ms between
    the window's edges, the target's breakpoints and the pulses (F is smooth in between)."""
    tracking = problem.tracking
    t0, t1 = tracking.times[0], tracking.times[-1]
    cuts = np.unique([t0, t1, *tracking.times, *[t for t in times if t0 < t < t1]])
    nodes, weights = np.polynomial.legendre.leggauss(16)
    points, factors = [], []
    for a, b in zip(cuts[:-1], cuts[1:]):
        pieces = np.linspace(a, b, int(np.ceil((b - a) / 0.002)) + 1)
        for c, d in zip(pieces[:-1], pieces[1:]):
            points.append(0.5 * (c + d) + 0.5 * (d - c) * nodes)
            factors.append(0.5 * (d - c) * weights)
    points, factors = np.concatenate(points), np.concatenate(factors)
    order = np.argsort(points)
    force = np.empty_like(points)
    force[order] = ref.ding(times, amps, problem.t_final, points[order])[:, 1]
    target = np.interp(points, tracking.times, tracking.values)
    return float(-tracking.weight * factors @ (force - target) ** 2)


def _reference_weighted(times, amps, problem) -> float:
    """J of a weighted sum on Ding 2003: final values, tracking, and the charge sum_i eta_i."""
    final = ref.ding(times, amps, problem.t_final, np.array([problem.t_final]))[0, :5]
    weights = np.array([problem.weights.get(s, 0.0) for s in ("CN", "F", "A", "Km", "tau1")])
    return float(weights @ final) + _reference_objective(times, amps, problem) - problem.charge * float(np.sum(amps))


def _reference_gradient(times, amps, problem):
    def J(t, a):
        return _reference_weighted(t, a, problem)

    return ref.central_differences(J, times, amps, STEP)


@pytest.fixture(scope="module")
def ding2003():
    problem = load_problem(paths.PROBLEMS / "ding2003_tracking.toml")
    # a curve whose breakpoint (0.2 s) sits on a pulse and whose window starts between pulses
    curve = replace(problem.tracking, times=(0.12, 0.2, 0.38), values=(50.0, 180.0, 120.0))
    # a weighted sum of all three kinds of term: F(T) and A(T), the curve, the charge
    weighted = replace(problem, tracking=curve, weights={"F": 1.0, "A": 0.01}, charge=20.0)
    return problem, replace(problem, tracking=curve), weighted


@pytest.mark.parametrize("which", [0, 1, 2], ids=["value over a window", "curve", "weighted sum with charge"])
def test_adjoint_gradient_matches_differences_of_an_independent_integration(fmu_dir, ding2003, which):
    problem = ding2003[which]
    file = FmuFile(paths.fmu_path(problem.model, fmu_dir))
    shooting = PulseShooting(file, problem)
    try:
        value, d_t, d_q = TrainGradient(shooting).value_and_quantity_gradients(
            TIMES, {"amplitudes": AMPLITUDES}, True, ("amplitudes",))
        objective = shooting.objective(TIMES, AMPLITUDES)
    finally:
        shooting.close()
        file.close()
    J, ref_t, ref_a = _reference_gradient(TIMES, AMPLITUDES, problem)
    assert value == pytest.approx(J, rel=1e-8) and objective == pytest.approx(J, rel=1e-8)
    assert np.abs(d_t - ref_t).max() <= 1e-6 * np.abs(ref_t).max()
    assert np.abs(d_q["amplitudes"] - ref_a).max() <= 1e-6 * np.abs(ref_a).max()
    # the certificate's own costate (CVODES on the Modelica source)
    J_c, d_t_c, d_q_c = train_gradient(symbolic_model(problem.model), problem, TIMES, {"amplitudes": AMPLITUDES})
    assert J_c == pytest.approx(J, rel=1e-8)
    assert np.abs(d_t_c[1:] - ref_t).max() <= 1e-6 * np.abs(ref_t).max()
    assert np.abs(d_q_c["amplitudes"] - ref_a).max() <= 1e-6 * np.abs(ref_a).max()


EXAMPLES = {"ding2003_tracking.toml": "amplitudes", "ding2007_tracking.toml": "widths",
            "ding2007_charge.toml": "widths", "hmed2018_charge.toml": "intensities"}
SECOND_START = {"widths": 0.00055, "intensities": 95.0}  # the second start of a problem whose times are fixed


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_optimum_reached_by_two_starts_is_certified_and_a_perturbation_is_not(fmu_dir, name):
    quantity = EXAMPLES[name]
    problem = load_problem(paths.PROBLEMS / name)
    solution, data = api.solve_and_certify(problem, fmu_dir)
    starts = data["solver"]["start_objectives"]
    if "times" not in problem.optimize:  # one start per solve: the second from other quantities
        other = replace(problem, quantities={**problem.quantities, quantity: (SECOND_START[quantity],) * problem.count})
        second = api.solve(other, fmu_dir)
        starts = [*starts, second.objective]
        assert np.abs(np.array(second.pulses[quantity]) - data["pulses"][quantity]).max() <= \
            1e-6 * np.subtract(*problem.bounds[quantity][::-1])
    assert len(starts) == 2 and abs(starts[0] - starts[1]) <= 1e-6 * abs(solution.objective)
    assert data["certificate"]["verdict"] == "holds", data["certificate"]["conditions"]
    if problem.model == "DingForceFatigue":  # the optimum's J from the independent integration, to
        # 1e-9 of J without any pulse (-weight * 150^2 * 0.3 s): J itself is a small residual
        pulses = data["pulses"]
        idle = problem.tracking.weight * 150.0 ** 2 * 0.3
        reference = _reference_objective(np.array(pulses["times"]), np.array(pulses["amplitudes"]), problem)
        assert abs(solution.objective - reference) <= 1e-9 * idle
    low, high = problem.quantity_bounds(next(q for q in _quantities(problem) if q.name == quantity))
    times, values = np.array(data["pulses"]["times"]), np.array(data["pulses"][quantity])
    moved_time = times.copy()
    moved_time[1] *= 0.99  # pulse 2, 1 % earlier (its gaps are inactive)
    others = {k: v for k, v in data["pulses"].items() if k not in ("times", "amplitudes", "unit_times")}
    bound = "amplitude conditions" if quantity == "amplitudes" else f"{quantity} conditions"
    cases = [((times, np.clip(values * 0.99, low, high)), bound)]
    if "times" in problem.optimize:
        cases.append(((moved_time, values), "KKT stationarity"))
    for strategy, broken in cases:
        quantities = {**others, quantity: strategy[1]} if quantity != "amplitudes" else others
        amplitudes = strategy[1] if quantity == "amplitudes" else data["pulses"]["amplitudes"]
        _, moved = api.solve_and_certify(problem, fmu_dir, strategy=(strategy[0], amplitudes, quantities))
        failed = [c["name"] for c in moved["certificate"]["conditions"] if c["verdict"] == "fails"]
        assert moved["certificate"]["verdict"] == "fails" and any(n.startswith(broken) for n in failed), failed
        assert moved["objective"] < solution.objective


def _quantities(problem):
    from fatigue_opt.modelica import declaration

    return declaration(problem.model).pulse.quantities.values()


@pytest.mark.parametrize("name", ["ding2007_tracking.toml", "ding2007_charge.toml"])
def test_tracking_and_charge_round_trip_through_the_problem_document(name):
    problem = load_problem(paths.PROBLEMS / name)
    again = problem_from_dict(problem_to_dict(problem), problem.source)
    assert again == problem
    if problem.tracking:
        assert again.tracking.target(0.125) == pytest.approx(100.0)  # N, halfway up the ramp


def test_the_charge_of_a_pulse_is_the_product_of_the_declared_quantities():
    problem = load_problem(paths.PROBLEMS / "ding2007_charge.toml")
    value, gradient = problem.charge_term({"amplitudes": [1.0, 0.5] + [0.0] * 6, "widths": [0.0004, 0.0002] + [0.0] * 6})
    assert value == pytest.approx(-50000.0 * (0.0004 + 0.0001))  # N
    assert gradient["widths"][:2] == pytest.approx([-50000.0, -25000.0])
    assert gradient["amplitudes"][:2] == pytest.approx([-20.0, -10.0])
    assert problem.charge_unit() == "s"


BASE = '[model]\nname = "DingForceFatigue"\n[pulses]\ncount = 2\n[objective_pulses]\nmaximize = "weighted"\n'


@pytest.mark.parametrize("table, key, expected", [
    ('output = "Es"\nweight = 1.0\ntarget = 100.0\nwindow = [0.1, 0.4]', "output",
     "expected a declared state objective (F, CN, A, Km, tau1)"),
    ("weight = 0.0\ntarget = 100.0\nwindow = [0.1, 0.4]", "weight", "expected a positive weight (per N^2 s)"),
    ("weight = 1.0\ntarget = 100.0\nwindow = [0.1, 0.5]", "window", "within [0, t_final = 0.4] s"),
    ("weight = 1.0\ntarget = 100.0", "window", "expected [t0, t1] in s with target"),
    ("weight = 1.0\ntarget = 100.0\nwindow = [0.1, 0.4]\ntarget_times = [0.1, 0.2]", "target",
     "expected either target (with window) or target_times and target_values"),
    ("weight = 1.0\ntarget_times = [0.1, 0.3, 0.2]\ntarget_values = [1.0, 2.0, 3.0]", "target_times",
     "at least two increasing times"),
    ("weight = 1.0\ntarget_times = [0.1, 0.2]\ntarget_values = [1.0]", "target_values", "expected 2 values"),
    ("weight = 1.0\ntarget = 1.0\nwindow = [0.1, 0.2]\nshape = 2", "shape", "unknown key"),
    ("[objective_pulses.charge]\nweight = -1.0", "weight", "expected a positive weight"),
])
def test_tracking_mistakes_name_the_key(table, key, expected):
    table = table if table.startswith("[") else "[objective_pulses.tracking]\n" + table
    with pytest.raises(ProblemError) as error:
        problem_from_dict(tomllib.loads(BASE + table), "t.toml")
    where = table.split("]")[0][1:]
    assert error.value.key == f"[{where}] {key}" and expected in str(error.value), str(error.value)
