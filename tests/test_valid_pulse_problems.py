"""Valid pulse problems that must solve (issue 9): evenly spread trains, crossed SLSQP probes,
a failed start among several, and a single pulse asked to move."""
from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import reference_models as ref
from fatigue_opt import cli, paths
from fatigue_opt.solvers import pulses
from fatigue_opt.api import baseline_result, solve
from fatigue_opt.fmu_driver import FmuError, FmuFile
from fatigue_opt.problems import load_problem

FMU_RESOLUTION = 1e-9  # the FMU counts communication points this close (relative) as one


def problem_file(tmp_path: Path, count: int, optimize: str = "[]", t_final: float = 0.4,
                 min_interval: float = 0.010, solver: str = "") -> Path:
    path = tmp_path / f"n{count}.toml"
    path.write_text(f'[model]\nname = "DingForceFatigue"\n[horizon]\nt_final = {t_final}\n'
                    f'[pulses]\ncount = {count}\nmin_interval = {min_interval}\noptimize = {optimize}\n{solver}')
    return path


def reference_force(times, amplitudes, t_final) -> float:
    return ref.ding(times, amplitudes, t_final, np.array([t_final]))[0, 1]


def assert_sampled_without_tiny_steps(trajectory, times, t_final):
    t = np.asarray(trajectory["time"])
    assert t[0] == 0.0 and t[-1] == t_final
    assert np.diff(t).min() > 5 * FMU_RESOLUTION * max(1.0, t_final)  # never a zero or sub-resolution step
    assert all(p in t for p in times if 0 < p < t_final)  # each pulse is a sample (its right limit)


@pytest.mark.parametrize("count", [5, 8, 10, 40])
def test_an_evenly_spread_train_is_simulated(fmu_dir, tmp_path, capsys, count):
    path = problem_file(tmp_path, count)
    report = ["--report", str(tmp_path / "report.pdf")] if count == 8 else []
    code = cli.main(["--fmu-dir", str(fmu_dir), "solve", str(path), "--out", str(tmp_path / "out"), *report])
    assert code == 0, capsys.readouterr().err
    data = json.loads((tmp_path / "out" / "result.json").read_text())
    times = [0.4 * i / count for i in range(count)]
    assert data["status"] == "evaluated" and data["pulses"]["times"] == times
    assert data["objective"] == pytest.approx(reference_force(times, [1.0] * count, 0.4), rel=1e-7)
    assert_sampled_without_tiny_steps(data["trajectory"], times, 0.4)
    if report:
        assert (tmp_path / "report.pdf").stat().st_size > 10_000


@pytest.mark.parametrize("count,min_interval", [(5, 0.010), (8, 0.025), (10, 0.010), (40, 0.010)])
def test_the_evenly_spread_baseline_is_simulated(fmu_dir, tmp_path, count, min_interval):
    # with min_interval = 25 ms the initial train of Bakir et al. (last gap 20 ms) is infeasible
    problem = load_problem(problem_file(tmp_path, count, '["times"]', min_interval=min_interval))
    data = baseline_result(problem, fmu_dir)
    times = [0.4 * i / count for i in range(count)]
    assert data["pulses"]["times"] == times and data["status"] == "evaluated"
    assert data["objective"] == pytest.approx(reference_force(times, [1.0] * count, 0.4), rel=1e-7)


def test_one_pulse_asked_to_move_is_simulated_and_says_why(fmu_dir, tmp_path, capsys):
    path = problem_file(tmp_path, 1, '["times"]')
    code = cli.main(["--fmu-dir", str(fmu_dir), "solve", str(path), "--out", str(tmp_path / "out")])
    out = capsys.readouterr()
    assert code == 0, out.err
    data = json.loads((tmp_path / "out" / "result.json").read_text())
    assert data["status"] == "evaluated" and "nothing to optimize" in out.out
    assert data["objective"] == pytest.approx(reference_force([0.0], [1.0], 0.4), rel=1e-7)


def test_one_pulse_with_times_and_amplitudes_optimizes_the_amplitude(fmu_dir, tmp_path):
    problem = load_problem(problem_file(tmp_path, 1, '["times", "amplitudes"]'))
    problem = replace(problem, amplitudes=(0.5,), solver=replace(problem.solver, starts=1))
    solution = solve(problem, fmu_dir)
    assert solution.status == "converged" and "no time to optimize" in solution.message
    assert solution.pulses == {"times": [0.0], "amplitudes": [1.0]}  # F(T) grows with the amplitude


def test_a_crossed_train_is_the_train_it_describes(fmu_dir):
    """SLSQP may probe trains whose pulses crossed: they are evaluated in time order, each pulse
    keeping its amplitude, and the derivatives belong to the pulses as given."""
    problem = load_problem(paths.PROBLEMS / "bakir_times_amplitudes.toml")
    ordered_t = np.array(ref.BAKIR_TRAIN)
    ordered_a = np.array([1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3])
    crossed = [0, 1, 5, 3, 4, 2, 7, 6]  # pulses 3 and 6, 7 and 8 swapped
    file = FmuFile(paths.fmu_path(problem.model, fmu_dir))
    shooting = pulses.PulseShooting(file, problem)
    try:
        value, d_t, d_a = shooting.value_and_gradients(ordered_t, ordered_a, True, True)
        value_x, d_t_x, d_a_x = shooting.value_and_gradients(ordered_t[crossed], ordered_a[crossed], True, True)
    finally:
        shooting.close()
        file.close()
    assert value == pytest.approx(reference_force(ordered_t, ordered_a, 0.4), rel=1e-8)
    assert value_x == value
    assert np.array_equal(d_a_x, d_a[crossed]) and np.array_equal(d_t_x, np.append(0.0, d_t)[crossed][1:])


def test_a_long_train_survives_the_crossed_probes_of_slsqp(fmu_dir, tmp_path, monkeypatch):
    # T = 10 s, 40 pulses at least 1 ms apart: SLSQP's iterates cross pulses, which the FMU
    # refused (the whole multi-start was lost)
    path = problem_file(tmp_path, 40, '["times"]', t_final=10.0, min_interval=0.001,
                        solver="[solver]\nstarts = 1\nmax_iterations = 15\n")
    crossed, in_order = [], pulses.in_time_order

    def spy(times, amplitudes):
        crossed.append(bool(np.any(np.diff(times) < 0)))
        return in_order(times, amplitudes)

    monkeypatch.setattr(pulses, "in_time_order", spy)
    solution = solve(load_problem(path), fmu_dir)
    assert any(crossed)
    # where SLSQP stands after 15 iterations on this ill-conditioned train follows the last bits of
    # J and its gradient (it moved with rounding-level changes of the FMU and with the order of the
    # test files): it has come back to a feasible train or not; both are kept as they must be
    times = np.array(solution.pulses["times"])
    if solution.status == "failed":
        (failure,) = solution.solver["failed_starts"]
        found = re.fullmatch(r"start 1: SLSQP ended on an infeasible train \(a gap (\S+) s below min_interval\): "
                             r"Iteration limit reached", failure)
        assert found, failure
        assert pulses.REPAIR_LIMIT * 10.0 < float(found.group(1)) <= 0.001
        assert times.tolist() == [0.25 * i for i in range(40)]  # the problem's own (feasible) train is kept
    else:
        assert solution.status == "max_iterations" and "failed_starts" not in solution.solver
        assert times[0] == 0.0 and np.diff(np.append(times, 10.0)).min() >= 0.001 - 1e-9
    assert solution.objective == pytest.approx(reference_force(times, [1.0] * 40, 10.0), rel=1e-7)


def test_a_failed_start_keeps_the_best_of_the_others(fmu_dir, monkeypatch):
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    problem = replace(problem, solver=replace(problem.solver, starts=3))
    every = solve(problem, fmu_dir).solver["start_objectives"]
    real, second = pulses.minimize, pulses.feasible_starts(problem)[1][1:] / problem.t_final

    def minimize_refused_in_start_2(function, z0, *args, **kw):  # known by its start: the starts may run in processes
        if np.array_equal(z0, second):
            raise FmuError("DingForceFatigue.fmu: a probe the FMU refused")
        return real(function, z0, *args, **kw)

    monkeypatch.setattr(pulses, "minimize", minimize_refused_in_start_2)
    pulses.end_start_processes()  # the one kept from the first solve has the module as it was then
    solution = solve(problem, fmu_dir)
    assert solution.solver["failed_starts"] == ["start 2: DingForceFatigue.fmu: a probe the FMU refused"]
    assert solution.solver["start_objectives"] == [every[0], every[2]]
    assert solution.objective == max(every[0], every[2]) and solution.status == "converged"
    assert "1 failed, first start 2" in solution.message


def test_a_train_slsqp_leaves_just_short_of_a_gap_is_moved_onto_the_constraints():
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    times = np.array([0.0, 0.01 - 3e-9, 0.05, 0.1, 0.2, 0.3, 0.38, 0.39 + 4e-9])
    moved = pulses._onto_constraints(problem, times)
    gaps = np.diff(np.append(moved, 0.4))
    assert gaps.min() >= 0.010 - 1e-15 and np.abs(moved - times).max() <= 4e-9 + 1e-15
    assert np.array_equal(moved[2:7], times[2:7])  # pulses that met the constraints stay
