"""The adjoint gradient of a pulse train (fatigue_opt.solvers.pulse_gradient) against central
differences of the independent scipy integration of the Ding equations (reference_models)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import reference_models as ref
from fatigue_opt import paths
from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.problems import load_problem
from fatigue_opt.solvers.pulse_gradient import TrainGradient
from fatigue_opt.solvers.pulses import PulseShooting

STEP = 1e-5  # s and 1: central differences of the reference, truncation ~1e-10 relative


def _reference_gradient(times, amps, t_final, weights):
    def J(t, a):
        final = ref.ding(t, a, t_final, np.array([t_final]))[0, :5]
        return float(np.dot(weights, final))

    return ref.central_differences(J, times, amps, STEP)


def _adjoint(fmu_dir, problem, times, amps):
    file = FmuFile(paths.fmu_path(problem.model, fmu_dir))
    shooting = PulseShooting(file, problem)
    try:
        weights = shooting.weights
        value, d_t, d_q = TrainGradient(shooting).value_and_quantity_gradients(times, {"amplitudes": amps}, True,
                                                                              ("amplitudes",))
        return weights, (value, d_t, d_q["amplitudes"])
    finally:
        shooting.close()
        file.close()


@pytest.mark.parametrize("count, t_final", [(8, 0.4), (16, 0.8)])
def test_adjoint_gradient_matches_differences_of_an_independent_integration(fmu_dir, count, t_final):
    problem = load_problem(paths.PROBLEMS / "bakir_fatigue.toml")  # weights on F and the fatigue states
    problem = replace(problem, count=count, t_final=t_final)
    rng = np.random.default_rng(7)
    gaps = 0.012 + rng.dirichlet(np.ones(count)) * (t_final - 0.012 * count)
    times = np.concatenate([[0.0], np.cumsum(gaps[:-1])])
    amps = rng.uniform(0.3, 1.0, count)
    weights, (value, d_t, d_a) = _adjoint(fmu_dir, problem, times, amps)
    J, ref_t, ref_a = _reference_gradient(times, amps, t_final, weights)
    assert value == pytest.approx(J, rel=1e-8)
    assert np.abs(d_t - ref_t).max() <= 1e-6 * np.abs(ref_t).max()
    assert np.abs(d_a - ref_a).max() <= 1e-6 * np.abs(ref_a).max()


def test_a_crossed_train_gets_the_gradient_of_the_train_it_describes(fmu_dir):
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    times = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.35, 0.38])
    amps = np.linspace(0.5, 1.0, 8)
    swap = [0, 1, 2, 3, 5, 4, 6, 7]  # pulses 5 and 6 exchanged: the same physical train
    _, (value, d_t, d_a) = _adjoint(fmu_dir, problem, times, amps)
    _, (value_x, d_t_x, d_a_x) = _adjoint(fmu_dir, problem, times[swap], amps[swap])
    assert value_x == value
    assert np.array_equal(np.r_[0.0, d_t_x], np.r_[0.0, d_t][swap]) and np.array_equal(d_a_x, d_a[swap])
