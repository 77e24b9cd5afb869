"""The certificate's replay gives each variable on both sides of a sample that sits on an edge,
where the input (an effort interval) or the relations (a pulse) change: a stored trajectory may
show either. The left side must come from the segment before the edge (before the first: the
start values), the right side from the segment after it (certify/replay.py, Samples). Checked
against the model's algebraic function called at each sample with the segment's arguments
chosen here, on a pulse train (Es jumps at each pulse) and on an effort control (VeltinkRiener's
activation u follows the input current)."""
from __future__ import annotations

import numpy as np
import pytest

from fatigue_opt import paths
from fatigue_opt.certify.effort import effort_integrators, effort_start
from fatigue_opt.certify.pulses import Train
from fatigue_opt.certify.replay import Samples
from fatigue_opt.certify.symbolic import symbolic_model
from fatigue_opt.problems import load_problem


def _times(edges):
    """Every edge and every segment's middle."""
    edges = np.asarray(edges, float)
    return np.sort(np.concatenate([edges, (edges[:-1] + edges[1:]) / 2]))


def _expected(samples: Samples, function, name: str, args_of):
    """The algebraic `name` at every sample, called one by one with args_of(t, side)."""
    row = samples.sm.algebraics.index(name)
    return np.array([[float(function(t, samples.x[i], *args_of(t, side))[row]) for side in ("left", "right")]
                     for i, t in enumerate(samples.times)])


def _pulse_samples():
    """The Bakir initial train's samples at its pulses and between them, and the train."""
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    sm = symbolic_model(problem.model)
    train = Train(sm, problem, np.array(problem.start_times()), {"amplitudes": np.ones(problem.count)})
    edges = np.asarray(train.edges)
    before = train.relations(np.nextafter(0.0, -np.inf))
    return Samples(sm, train.ig, train.x0, edges, lambda k: (train.u, train.p, train.relations(edges[k])),
                   _times(edges), (train.u, train.p, before)), train


def test_a_sample_on_a_pulse_shows_the_relations_before_and_after_it():
    samples, train = _pulse_samples()
    edges = np.asarray(train.edges)
    before = train.relations(np.nextafter(0.0, -np.inf))

    def args_of(t, side):
        k = int(np.searchsorted(edges, t, side="right")) - 1  # the segment that starts at or before t
        if side == "left" and t == edges[k]:  # on an edge: the segment before it
            return train.u, train.p, before if k == 0 else train.relations(edges[k - 1])
        return train.u, train.p, train.relations(edges[min(k, len(edges) - 2)])

    got = samples.column("Es")
    assert np.any(got[:, 0] != got[:, 1])  # Es jumps at the pulses: the two sides differ there
    np.testing.assert_allclose(got, _expected(samples, train.ig.algebraics, "Es", args_of), rtol=1e-13, atol=0)


def test_a_sample_on_an_interval_edge_shows_the_input_before_and_after_it():
    problem = load_problem(paths.PROBLEMS / "veltink_current.toml")
    sm = symbolic_model(problem.model)
    ig = effort_integrators(sm, problem)
    p, r = np.zeros(0), np.zeros(sm.r.numel())
    u = np.where(np.arange(problem.intervals) % 2 == 0, 0.02, 0.07)  # A: alternating, inside [0, 0.08]
    start = np.array([sm.input_starts[n] for n in sm.inputs])
    edges = np.asarray(problem.interval_edges(), float)
    samples = Samples(sm, ig, effort_start(sm, problem), edges, lambda k: (u[k], p, r), _times(edges),
                      (start, p, r))

    def args_of(t, side):
        k = int(np.searchsorted(edges, t, side="right")) - 1
        if side == "left" and t == edges[k]:
            return (start if k == 0 else u[k - 1]), p, r
        return u[min(k, len(u) - 1)], p, r

    (current,) = sm.inputs
    inputs = samples.column(current)
    expected_inputs = np.array([[float(np.atleast_1d(args_of(t, side)[0])[0]) for side in ("left", "right")]
                                for t in samples.times])
    np.testing.assert_array_equal(inputs, expected_inputs)
    got = samples.column("u")
    assert np.any(got[:, 0] != got[:, 1])
    np.testing.assert_allclose(got, _expected(samples, ig.algebraics, "u", args_of), rtol=1e-13, atol=0)


def test_a_kept_column_cannot_be_written():
    samples, _ = _pulse_samples()
    column = samples.column("Es")
    with pytest.raises(ValueError):
        column[0, 0] = 1.0
    assert samples.algebraic_columns(["Es", "Es"])["Es"] is column  # asked twice: computed once
