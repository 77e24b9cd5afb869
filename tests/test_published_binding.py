"""A published number is compared only with a certified optimum of the problem it was published
for: a problem with `published = "bakir"` (or a thesis row) but another parameter, T or
constraint says nothing of the paper's optimum, and the certificate must not say it does."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fatigue_opt import paths
from fatigue_opt.api import solve
from fatigue_opt.certify import certify_result
from fatigue_opt.problems import load_problem
from fatigue_opt.results import solution_to_dict
from fatigue_opt.studies.published import BAKIR_TRAINS, of_bakir_problem, of_thesis_problem

BAKIR = load_problem(paths.PROBLEMS / "bakir_times.toml")
J1 = load_problem(paths.PROBLEMS / "j1.toml")
BOCOP = np.array(BAKIR_TRAINS["Bocop (direct)"][0])


def certified(problem, fmu_dir) -> dict:
    return certify_result(solution_to_dict(solve(problem, fmu_dir)), fmu_dir)


def test_the_seed_problems_keep_their_comparison(bakir_run, thesis_run):
    assert bakir_run.results["pulse times"]["certificate"]["published"]["could_be_optimal"] is False
    assert thesis_run.results["J1"]["certificate"]["published"]["could_be_optimal"] is False


def test_a_bakir_problem_with_another_parameter_is_not_compared(fmu_dir):
    # the reviewer's case: A_rest = 3500 reached F(T) = 395.16 N, "against 339.3 N" of another problem
    certificate = certified(replace(BAKIR, parameters={"A_rest": 3500.0}), fmu_dir)
    assert certificate["verdict"] == "holds"
    assert "published" not in certificate


def test_a_bakir_problem_over_another_horizon_is_not_compared(fmu_dir):
    certificate = certified(replace(BAKIR, t_final=0.5, min_interval=0.005, times=None), fmu_dir)
    assert "published" not in certificate


def test_a_thesis_problem_over_another_horizon_is_not_compared(fmu_dir):
    certificate = certified(replace(J1, t_final=20.0, intervals=200), fmu_dir)
    assert certificate["verdict"] == "holds"
    assert "published" not in certificate


@pytest.mark.parametrize("change, expected", [
    ({}, True), ({"t_final": 20.0}, False), ({"parameters": {"F": 0.03}}, False), ({"lower": None}, True),
    ({"intervals": 100}, True),  # a piecewise-constant effort on any grid is one of the thesis' efforts
    ({"parameters": {"F": 0.0206, "R": 0.0084}}, True),  # the Modelica defaults, written out
])
def test_the_thesis_problem_is_its_model_parameters_and_horizon(change, expected):
    assert of_thesis_problem(replace(J1, **change)) is expected


def test_a_train_of_bakirs_problem_has_their_amplitudes_gaps_and_start():
    ones = {"amplitudes": np.ones(8)}
    assert of_bakir_problem(BAKIR, BOCOP, ones)
    assert not of_bakir_problem(BAKIR, BOCOP, {"amplitudes": np.r_[np.ones(7), 0.9]})
    closer = BOCOP.copy()
    closer[2] = closer[1] + 0.009  # 9 ms after the pulse before it
    assert not of_bakir_problem(BAKIR, closer, ones)
    assert not of_bakir_problem(BAKIR, BOCOP + 0.001, ones)  # the first pulse after t = 0
    assert not of_bakir_problem(replace(BAKIR, weights={"F": 1.0, "A": 1.0}), BOCOP, ones)
    assert not of_bakir_problem(replace(BAKIR, min_interval=0.005), closer, ones)  # the problem allows it; theirs not
