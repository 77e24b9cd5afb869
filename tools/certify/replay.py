"""Are the stored numbers those of the stored strategy? The strategy is simulated again on the
symbolic path (CVODES at rtol 1e-12) and every stored number is compared: objective, final
state, metrics and each trajectory sample."""
from __future__ import annotations

import math

import numpy as np

from fatigue_opt.problems import EffortProblem, PulseProblem
from fatigue_opt.solution import effort_metrics, trapezoid_metrics
from fatigue_opt.certify.conditions import CertificateError, condition
from fatigue_opt.certify.effort import effort_integrators, effort_start, effort_weights
from fatigue_opt.certify.pulses import Train
from fatigue_opt.certify.symbolic import Integrators, SymbolicModel

# Relative agreement a stored number must reach, per unit of the FMU integrator's tolerance
# (solver.tolerance, 1e-10 by default: 1e-7). Measured on honest results at 1e-10 (objective,
# final state, trajectory, metrics): j1 3e-10, 1e-9, 1e-9, 1.2e-9; bakir_times 2e-10, 2e-10,
# 4e-10; 40 pulses over 1 s 4e-11, 2e-10, 3e-10. A tampered number (MA x 1.5) is off by 0.5.
# The tolerance is read from the result itself, so it is capped: a file claiming solver.tolerance
# = 0.009 would otherwise have its numbers accepted to 900 %. Measured on bakir_times: 1.6e-7 at
# tolerance 1e-6, 3e-2 at 9e-3 (not certifiable, and said so); j1 1.3e-8 even at 9e-3.
AGREEMENT_PER_TOLERANCE = 1e3
AGREEMENT_FLOOR = 1e-8
AGREEMENT_CAP = 1e-5


def agreement_tolerance(problem) -> float:
    return min(AGREEMENT_CAP, max(AGREEMENT_FLOOR, AGREEMENT_PER_TOLERANCE * problem.solver.tolerance))


class Samples:
    """The state at given times, with every variable's value on both sides of each sample
    (inputs and relations change at interval edges and pulses; stored values may show either).

    A sample at s belongs to the segment [e_k, e_k+1] with e_k < s <= e_k+1 (the first segment
    also holds s = e_0); each segment is one CVODES run from its start with the segment's samples
    as output points, so the integrator is not restarted at every sample."""

    def __init__(self, sm: SymbolicModel, ig: Integrators, x0, edges, segment_args, times, left_args):
        self.sm, self.ig = sm, ig
        edges = np.asarray(edges, float)
        times = np.asarray(times, float)
        last = len(edges) - 2
        segment = np.minimum(np.searchsorted(edges[1:-1], times, side="left"), last)
        self.x = np.zeros((len(times), sm.x.numel()))
        x = np.asarray(x0, float)
        for k in range(last + 1):
            rows = np.flatnonzero(segment == k)
            a, h = edges[k], edges[k + 1] - edges[k]
            offsets = times[rows] - a
            later = offsets > 0
            self.x[rows[~later]] = x  # at the segment's start (t = e_0, or times before it)
            if h <= 0 and not later.any():
                continue
            span = max(h, float(offsets.max(initial=0.0)))
            grid = np.unique(np.append(offsets[later], h)) / span
            states = self.ig.along(x, a, span, grid, *segment_args(k))
            self.x[rows[later]] = states[np.searchsorted(grid, offsets[later] / span)]
            x = states[np.searchsorted(grid, h / span)]
        # each sample's arguments on its left and right, as indices into self.args: segment k's at
        # k, those before the first segment last
        self.args = [segment_args(k) for k in range(last + 1)] + [left_args]
        at_end = (segment < last) & (times == edges[segment + 1])
        self.right = np.where(at_end, segment + 1, segment)
        self.left = np.where(times > edges[segment], segment, np.where(segment == 0, last + 1, segment - 1))
        self.times = times
        self.final = x
        self._algebraic: dict[str, np.ndarray] = {}

    def column(self, name: str) -> np.ndarray:
        """Samples of `name`: shape (samples, 2), the left and right values."""
        sm = self.sm
        if name in sm.states:
            value = self.x[:, sm.states.index(name)]
            return np.stack([value, value], axis=1)
        if name in sm.inputs:
            u = self._argument(0)[:, sm.inputs.index(name)]
            return np.stack([u[self.left], u[self.right]], axis=1)
        if name in sm.algebraics:
            return self.algebraic_columns([name])[name]
        raise CertificateError(f"the trajectory column {name!r} is not a variable of {sm.name}")

    def algebraic_columns(self, names) -> dict[str, np.ndarray]:
        """Samples of the algebraic variables `names`, each as column() gives it: those not yet
        computed in one mapped call per side (only their rows are converted: a model has up to
        124 algebraic variables, a trajectory stores a few)."""
        missing = [name for name in dict.fromkeys(names) if name not in self._algebraic]
        if missing:
            rows = [self.sm.algebraics.index(name) for name in missing]
            f = self.ig.algebraics.map(len(self.times))
            u, p, r = (self._argument(j) for j in range(3))
            left, right = (np.array(f(self.times[None, :], self.x.T, u[side].T, p[side].T, r[side].T)[rows, :])
                           for side in (self.left, self.right))
            for i, name in enumerate(missing):
                column = np.stack([left[i], right[i]], axis=1)
                column.flags.writeable = False  # kept: a caller that wrote into it would change later reads
                self._algebraic[name] = column
        return {name: self._algebraic[name] for name in names}

    def _argument(self, j: int) -> np.ndarray:
        """Argument j (0 the input, 1 the parameters, 2 the relations) of each of self.args, one row each."""
        return np.array([np.atleast_1d(np.asarray(args[j], float)) for args in self.args]).reshape(len(self.args), -1)


def _relative(stored, replayed) -> float:
    return abs(stored - replayed) / max(1.0, abs(replayed))


def compare_trajectory(samples: Samples, trajectory: dict, tolerance: float) -> dict:
    worst = (0.0, "", 0)
    samples.algebraic_columns([name for name in trajectory if name in samples.sm.algebraics])  # in one pass
    for name, column in trajectory.items():
        if name == "time":
            continue
        both = samples.column(name)
        stored = np.asarray(column, float)
        # an absolute floor as for the other numbers: a column that is 0 in the FMU and 1e-22 on
        # the symbolic path (MF with F = 0, CN with amplitudes 0) agrees
        scale = max(1.0, float(np.max(np.abs(both))))
        residual = np.min(np.abs(both - stored[:, None]), axis=1) / scale
        k = int(np.argmax(residual))
        if residual[k] > worst[0] or not worst[1]:
            worst = (float(residual[k]), name, k)
    value, name, k = worst
    return condition("trajectory reproduced", f"max over columns and samples of |stored - recomputed| / "
                     f"max(1, max |column|) (worst: {name} at t = {samples.times[k]:.6g} s)", value, tolerance,
                     "relative")


def compare_final_state(sm: SymbolicModel, final: np.ndarray, stored: dict, tolerance: float, source: str) -> dict:
    if sorted(stored) != sorted(sm.states):
        raise CertificateError(f"{source}: final_state has {sorted(stored)}, expected the states of {sm.name}: "
                               f"{sorted(sm.states)}")
    residual = {s: _relative(stored[s], final[i]) for i, s in enumerate(sm.states)}
    worst = max(residual, key=residual.get)
    return condition("final state reproduced", f"max |stored - recomputed| / max(1, |recomputed|) over the states "
                     f"(worst: {worst})", residual[worst], tolerance, "relative")


def compare_objective(J: float, stored: float, tolerance: float) -> dict:
    return condition("objective reproduced", "J of the result recomputed from the Modelica source by CVODES",
                     _relative(stored, J), tolerance, "relative")


def _compare_numbers(stored, recomputed, where: str, source: str) -> list[tuple[float, str]]:
    """Pairs (relative difference, key) of two equally shaped dicts of numbers (None: not finite)."""
    if isinstance(recomputed, dict):
        if not isinstance(stored, dict) or sorted(stored) != sorted(recomputed):
            raise CertificateError(f"{source}: {where} has keys {sorted(stored) if isinstance(stored, dict) else stored!r}"
                                   f", expected {sorted(recomputed)}")
        return [pair for key in recomputed
                for pair in _compare_numbers(stored[key], recomputed[key], f"{where}.{key}", source)]
    finite = recomputed is not None and math.isfinite(recomputed)
    if not finite:
        return [(0.0 if stored is None else math.inf, where)]
    if not isinstance(stored, (int, float)) or isinstance(stored, bool):
        return [(math.inf, where)]
    return [(_relative(stored, recomputed), where)]


def compare_units(problem, data: dict) -> dict:
    """The stored units (result.json units, the CSV's and the tables' headers) as the Modelica
    source declares them, one for every trajectory column: a number in the wrong unit is a wrong
    number, and one without its unit is read in whatever unit the reader guesses."""
    from fatigue_opt.modelica import declaration

    model = declaration(problem.model)
    units = data.get("units") or {}
    declared = lambda name: "s" if name == "time" else model.unit(name)  # noqa: E731
    wrong = [f"{name} [{unit}], declared [{declared(name)}]" for name, unit in units.items() if unit != declared(name)]
    wrong += [f"{name} without its unit [{declared(name)}]" for name in data["trajectory"] if name not in units]
    return condition("units as the model declares them", "stored units that differ from the Modelica declarations, "
                     "and trajectory columns without one" + (f": {'; '.join(wrong[:5])}" if wrong else ": none"),
                     len(wrong), 0.0, "units")


def _with_stored_ratios(replayed: dict, stored) -> dict:
    """a, b, c as replayed; their ratios from the stored a, b, c (themselves compared with the
    replay): a ratio by b = 0 is ill-conditioned (the FMU gives b = 0 exactly with F = 0, CVODES
    -1.4e-22, so a/b is null against -2e25)."""
    parts = [stored.get(k) if isinstance(stored, dict) else None for k in ("a", "b", "c")]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in parts):
        return replayed
    ratios = {k: v for k, v in effort_metrics(*map(float, parts)).items() if k not in ("a", "b", "c")}
    return {**replayed, **ratios}


def replay_effort(sm: SymbolicModel, problem: EffortProblem, data: dict, u: np.ndarray, source: str) -> list[dict]:
    tolerance = agreement_tolerance(problem)
    ig = effort_integrators(sm, problem)
    p, r = np.zeros(0), np.zeros(sm.r.numel())
    edges = problem.interval_edges()
    start = [sm.input_starts[n] for n in sm.inputs]
    samples = Samples(sm, ig, effort_start(sm, problem), edges, lambda k: (u[k], p, r), data["trajectory"]["time"],
                      (start, p, r))
    final = samples.final
    J = float(effort_weights(sm, problem) @ final)
    conditions = [compare_objective(J, data["objective"], tolerance),
                  compare_final_state(sm, final, data["final_state"], tolerance, source),
                  compare_trajectory(samples, data["trajectory"], tolerance), compare_units(problem, data)]
    from fatigue_opt.solvers.effort import thesis_form

    if "metrics" in data and not thesis_form(problem):
        raise CertificateError(f"{source}: metrics: the thesis' metrics are for ThreeCompartment, this result is on "
                               f"{problem.model}")
    if "metrics" in data:
        x = dict(zip(sm.states, final))
        metrics = _with_stored_ratios(effort_metrics(x["a"], x["b"], x["c"]), data["metrics"])
        trajectory = {"time": samples.times, **{n: samples.column(n)[:, 1] for n in ("MA", "MF")}}
        metrics["trapezoid"] = _with_stored_ratios(trapezoid_metrics(trajectory, edges, u),
                                                   data["metrics"].get("trapezoid") if isinstance(data["metrics"], dict)
                                                   else None)
        pairs = _compare_numbers(data["metrics"], metrics, "metrics", source)
        value, key = max(pairs)
        conditions.append(condition("metrics reproduced", f"max |stored - recomputed| / max(1, |recomputed|) "
                                    f"(worst: {key})", value, tolerance, "relative"))
    return conditions


def replay_pulses(sm: SymbolicModel, problem: PulseProblem, data: dict, times, quantities: dict,
                  source: str) -> list[dict]:
    tolerance = agreement_tolerance(problem)
    train = Train(sm, problem, times, quantities)
    args = lambda k: (train.u, train.p, train.relations(train.edges[k]))  # noqa: E731
    before = (train.u, train.p, train.relations(np.nextafter(0.0, -np.inf)))
    samples = Samples(sm, train.ig, train.x0, train.edges, args, data["trajectory"]["time"], before)
    final = samples.final
    J = float(np.array([problem.weights.get(s, 0.0) for s in sm.states]) @ final) + train.running_integral() + problem.charge_term(quantities)[0]
    return [compare_objective(J, data["objective"], tolerance),
            compare_final_state(sm, final, data["final_state"], tolerance, source),
            compare_trajectory(samples, data["trajectory"], tolerance), compare_units(problem, data)]
