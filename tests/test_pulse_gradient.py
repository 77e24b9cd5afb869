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


def test_a_selection_of_columns_without_df_dp_gets_its_own_count_whatever_came_before(fmu_dir, monkeypatch):
    """The C gradient takes the selected columns' count from the selection itself. With the time
    columns' df/dp nonzeros left out of the placements (as for a model whose selected columns
    have none: their nonzeros are the same, none, whatever their number), 8 columns after 3 and
    3 after 8 are the selections' own gradients; a count kept from the earlier call left entries
    unwritten, or wrote past the gradient's end."""
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    file = FmuFile(paths.fmu_path(problem.model, fmu_dir))
    shooting = PulseShooting(file, problem)
    try:
        adjoint = shooting.adjoint
        model, placement = adjoint.model, adjoint.model._placement

        def without_times(columns):
            keep, rows, places = placement(columns)
            quantity = model.patterns[1][1][keep] >= shooting.pulse.capacity
            return keep[quantity], rows[quantity], places[quantity]

        monkeypatch.setattr(model, "_placement", without_times)
        monkeypatch.setattr(model, "_placements", {})
        _, times, values = shooting._ordered(np.linspace(0.0, 0.35, 8), shooting.values())
        train = shooting._train(times, values)

        def gradient(columns):
            adjoint.reset()
            return adjoint.gradients(train, columns)[1].copy()

        alone = {n: gradient(np.arange(n)) for n in (3, 8)}
        assert np.array_equal(alone[8][:3], alone[3]) and np.abs(alone[8]).max() > 0  # the jumps' terms
        for first, then in ((3, 8), (8, 3)):
            model._placements.clear()
            gradient(np.arange(first))
            assert np.array_equal(gradient(np.arange(then)), alone[then])
    finally:
        shooting.close()
        file.close()


PULSE_MODELS = ["DingForceFatigue", "Ding2007", "Hmed2018", "Marion2009", "Marion2013", "Marion2013PulseWidth"]


@pytest.mark.parametrize("model", PULSE_MODELS)
def test_the_compiled_derivatives_with_their_frozen_work_equal_the_jacobians_of_the_source(model):
    """ModelDerivatives (frozen work per group of nodes, one exp per node) against CasADi's
    jacobians of the front end's right-hand side, at nodes around the events and 12 s after the
    last one (there the shared exponential leaves exp(+-300) from the group's first node, so the
    group is split)."""
    import casadi as ca

    from fatigue_opt.modelica import declaration, explicit_model
    from fatigue_opt.solvers.pulse_gradient import ModelDerivatives

    pulse = declaration(model).pulse
    slots = range(pulse.capacity)
    selected = tuple([pulse.time(i) for i in slots] + [q.element(i) for q in pulse.quantities.values() for i in slots])
    derivatives = ModelDerivatives(model, selected)
    em = explicit_model(model)
    names = [v.name for v in em.parameters]
    dx = ca.substitute(em.dx, em.u, ca.DM([float(v.start or 0.0) for v in em.inputs])) if em.u.numel() else em.dx
    p_sel = ca.vertcat(*[em.p[names.index(s)] for s in selected])
    reference = ca.Function("reference", [em.t, em.x, em.p, em.r], [ca.jacobian(dx, em.x), ca.jacobian(dx, p_sel)])

    rng = np.random.default_rng(3)
    p = np.array([derivatives.defaults[name] for name in derivatives.parameters])
    count = 6
    p[names.index(pulse.count)] = count
    for i in slots:  # pulses every 25 ms, the unused slots parked after the end
        p[names.index(pulse.time(i))] = 0.025 * i if i < count else 100.0
    tau = derivatives.events(p)[0]
    t = np.sort(np.concatenate([rng.uniform(0.0, 0.2, 40), rng.uniform(0.2, 12.0, 20)]))
    t = t[np.min(np.abs(t[:, None] - tau[None, :]), axis=1) > 1e-6]  # no node on an event
    t = t[: len(t) // 3 * 3]
    r = (t[:, None] >= tau[None, :]).astype(float)
    x0 = np.array([v.start if v.start is not None else 0.0 for v in em.states])
    x = x0 * rng.uniform(0.8, 1.2, (len(t), x0.size)) + rng.uniform(0.0, 1.0, (len(t), x0.size))
    columns = np.arange(len(selected))
    N, fu, rows, places = derivatives.transposed_reversed(t, x, p, tau, 3, columns)
    flip = (np.arange(len(t) // 3)[:, None] * 3 + np.arange(3)[::-1]).ravel()
    N, fu = N.reshape(len(t), *N.shape[2:]), fu.reshape(len(t), -1)
    for k, node in enumerate(flip):
        A, B = (m.full() for m in reference(t[node], x[node], p, r[node]))
        np.testing.assert_allclose(N[k].T, A, rtol=1e-12, atol=1e-12 * np.abs(A).max())
        dense = np.zeros((len(x0), len(columns)))
        dense[rows, places] = fu[k]
        np.testing.assert_allclose(dense, B, rtol=1e-12, atol=1e-12 * max(np.abs(B).max(), 1e-300))
    assert derivatives.groups > len(np.unique(r.sum(axis=1)))  # the span after the last pulse was split


def test_the_stiffness_bounds_bound_every_spectral_radius_and_keep_a_nan():
    """fmi_loops.scaled_bounds, which spares the panels' check its eigenvalues, against numpy's
    eigenvalues: on random sparse matrices (so that many are block triangular) it is never
    below a spectral radius; a NaN entry gives a NaN bound (that panel is then doubtful); where
    the plain scaled bound is within the limit it is that bound."""
    from fatigue_opt.solvers import fmi_loops
    from fatigue_opt.solvers.fmi_loops import doubles

    rng = np.random.default_rng(1)
    for trial in range(600):
        panels, stages, nx = int(rng.integers(1, 20)), 3, int(rng.integers(1, 8))
        N = rng.standard_normal((panels, stages, nx, nx)) * 10.0 ** rng.integers(-3, 3, (panels, stages, nx, nx))
        N *= rng.random(N.shape) < rng.uniform(0.2, 0.9)
        if trial % 11 == 0:
            N[rng.integers(panels), 1, rng.integers(nx), rng.integers(nx)] = np.nan
        x = rng.standard_normal((panels * stages, nx)) * 10.0 ** rng.integers(-3, 3, nx)
        limit = rng.uniform(0.1, 5.0)
        bound = np.empty(panels)
        assert fmi_loops.library().scaled_bounds(panels, stages * nx * nx, nx * nx, nx, doubles(N), len(x),
                                                 doubles(x), limit, doubles(bound)) == 0
        middle = N[:, 1]
        nan = np.isnan(middle).any(axis=(1, 2))
        assert np.isnan(bound[nan]).all()
        radius = np.array([np.abs(np.linalg.eigvals(m)).max() for m in middle[~nan]])
        assert (radius <= bound[~nan] * (1 + 1e-12)).all()
        d = np.abs(x).max(axis=0)
        plain = np.abs(middle * (d[:, None] / d[None, :])).sum(axis=-2).max(axis=-1)
        within = ~nan & (plain <= limit)
        np.testing.assert_allclose(bound[within], plain[within], rtol=1e-13, atol=0)
