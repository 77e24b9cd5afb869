"""Optimality of a pulse train (Bakir et al., Theorem 2.4, in general form): the costate gives
the gradient of J = w . x(T) + int L dt (L: the running reward of a tracking term, which adds
dL/dx to the costate's equation and no jump at the pulses) with respect to every pulse time (the jump of f at the pulse plus
the smooth dependence) and every per-pulse quantity the model declares (amplitudes, widths,
intensities); the KKT conditions with the interpulse constraints and the quantities' bounds
must hold. The names of the train's Modelica variables come from the model's declaration."""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from fatigue_opt.kinds.pulses import quantity_display
from fatigue_opt.modelica import declaration
from fatigue_opt.problems import PulseProblem
from fatigue_opt.studies.published import BAKIR_BEST, of_bakir_problem
from fatigue_opt.certify.conditions import condition
from fatigue_opt.certify.symbolic import Integrators, SymbolicModel, parameter_values, segment_params

PULSE_TOLERANCE = 1e-5  # relative effect on J of the KKT residual (gradient * T / |J|)
GRADIENT_AGREEMENT = 1e-5  # costate gradient against finite differences of the FMU
ACTIVE = 1e-9  # s (times) or 1 (amplitudes): a constraint this close is active


def train_values(problem: PulseProblem, times, quantities: dict) -> dict[str, float]:
    """The Modelica values of a train: count, times and each quantity, by declared name."""
    pulse = declaration(problem.model).pulse
    values = {pulse.count: problem.count, **{pulse.time(i): t for i, t in enumerate(times)}}
    for name, quantity in pulse.quantities.items():
        values.update({quantity.element(i): v for i, v in enumerate(quantities[name])})
    return values


def stored_quantities(problem: PulseProblem, pulses: dict) -> dict[str, np.ndarray]:
    """The quantities of a stored train (result.json pulses), each as an array."""
    return {name: np.asarray(pulses[name], float) for name in declaration(problem.model).pulse.quantities}


def pulse_parameters(sm: SymbolicModel, problem: PulseProblem, times, quantities: dict) -> dict[str, float]:
    return parameter_values(sm, {**problem.parameters, **train_values(problem, times, quantities)})


def pulse_integrators(sm: SymbolicModel, problem: PulseProblem, values: dict) -> Integrators:
    """Integrators whose pulse times and quantities stay symbolic (fixed values elsewhere)."""
    pulse = declaration(problem.model).pulse
    names = [pulse.time(i) for i in range(problem.count)]
    for quantity in pulse.quantities.values():
        names += [quantity.element(i) for i in range(problem.count)]
    return Integrators(sm, values, names, tracked=problem.tracking.output if problem.tracking else None)


class Train:
    """The segments between the relations' event times, with the values every evaluation needs."""

    def __init__(self, sm: SymbolicModel, problem: PulseProblem, times, quantities: dict, ig: Integrators | None = None,
                 x0=None):
        values = pulse_parameters(sm, problem, times, quantities)
        self.ig = ig or pulse_integrators(sm, problem, values)
        full = np.array([values[n] for n in sm.parameters])
        self.p = np.array([values[n] for n in self.ig.free])
        self.tau = np.array(ca.Function("tau", [sm.p], [sm.tau])(full)).ravel()
        self.x0 = np.array(ca.Function("x0", [sm.p], [sm.x0])(full)).ravel()
        # inputs a pulse problem does not drive (Marion2013's F_load) keep their start values, as in the FMU
        self.u = np.array([sm.input_starts.get(n) or 0.0 for n in sm.inputs])
        if x0 is not None:  # a train that starts from a given state (a session's later trains)
            self.x0 = np.asarray(x0, float)
        T = problem.t_final
        self.tracking = problem.tracking
        breaks = self.tracking.times if self.tracking else ()  # the running reward is smooth between them
        self.edges = sorted({0.0, T, *[t for t in (*self.tau, *breaks) if 0.0 < t < T]})

    def relations(self, t) -> np.ndarray:
        return (t >= self.tau).astype(float)  # right-continuous, as in the FMU

    def cost(self, a: float, b: float) -> tuple:
        """The tracking term's (w, c0, c1) on the segment [a, b], () without one."""
        return self.tracking.segment(a, b) if self.tracking and self.ig.tracked else ()

    def running_integral(self) -> float:
        """int L dt of the tracking term over the train (0 without one), forward by CVODES."""
        if not (self.tracking and self.ig.tracked):
            return 0.0
        x, total = self.x0, 0.0
        for a, b in zip(self.edges[:-1], self.edges[1:]):
            out = np.array(self.ig.forward_cost(x0=np.concatenate([x, [0.0]]), p=segment_params(
                a, b - a, self.u, self.p, self.relations(a), self.tracking.segment(a, b)))["xf"]).ravel()
            x, total = out[:-1], total + out[-1]
        return float(total)


def pulse_gradient(sm: SymbolicModel, problem: PulseProblem, times, amplitudes, ig: Integrators | None = None,
                   x0=None):
    """J = w . x(T), dJ/dt_i and dJ/deta_i from the costate (the other quantities the problem's;
    from the state x0 at t = 0 if given)."""
    pulse = declaration(problem.model).pulse
    quantities = {name: problem.start_values(q) for name, q in pulse.quantities.items()}
    J, d_times, d_quantities = train_gradient(sm, problem, times, {**quantities, "amplitudes": amplitudes}, ig, x0)
    return J, d_times, d_quantities["amplitudes"]


def train_gradient(sm: SymbolicModel, problem: PulseProblem, times, quantities: dict, ig: Integrators | None = None,
                   x0=None):
    """J = w . x(T), dJ/dt_i and {quantity: dJ/dq_i} from the costate (from the state x0 at
    t = 0 if given: a session's later trains)."""
    train = Train(sm, problem, times, quantities, ig, x0)
    ig, p, edges = train.ig, train.p, train.edges
    nx = sm.x.numel()
    pieces, x = [], train.x0
    for a, b in zip(edges[:-1], edges[1:]):
        pieces.append(ig.pieces(x, a, b, train.u, p, train.relations(a)))
        x = pieces[-1][1][-1]
    weights = np.array([problem.weights.get(s, 0.0) for s in sm.states])
    J = float(weights @ x)
    lam = weights.copy()
    q = np.zeros(ig.ntheta)
    running = np.zeros(1 if ig.tracked else 0)  # int L dt, accumulated backward
    jumps = {}
    for k in range(len(edges) - 2, -1, -1):
        a = edges[k]
        piece_edges, states = pieces[k]
        cost = train.cost(a, edges[k + 1])
        for j in range(len(piece_edges) - 2, -1, -1):
            s, h = piece_edges[j], piece_edges[j + 1] - piece_edges[j]
            out = np.array(ig.backward(x0=np.concatenate([states[j + 1], lam, q, running]),
                                       p=segment_params(s, h, train.u, p, train.relations(a), cost))["xf"])[:, -1]
            lam, q, running = out[nx:2 * nx], out[2 * nx:2 * nx + ig.ntheta], out[2 * nx + ig.ntheta:]
        # a pulse switching on at t = a moves with t_i: dJ/dt_i gets lambda . (f_before - f_after)
        before, after = train.relations(np.nextafter(a, -np.inf)), train.relations(a)
        for j in np.flatnonzero(after != before):
            f_before = np.array(ig.dynamics(a, states[0], train.u, p, before)).ravel()
            f_after = np.array(ig.dynamics(a, states[0], train.u, p, after)).ravel()
            jumps[j] = float(lam @ (f_before - f_after))
    index = {name: i for i, name in enumerate(ig.sensitivities)}
    pulse = declaration(problem.model).pulse
    d_times = np.array([q[index[pulse.time(i)]] + _jump_of(sm, jumps, pulse.time(i)) for i in range(problem.count)])
    d_quantities = {name: np.array([q[index[quantity.element(i)]] for i in range(problem.count)])
                    for name, quantity in pulse.quantities.items()}
    charge, d_charge = problem.charge_term(quantities)  # a sum over the pulses: exact, no state
    return J + float(running.sum()) + charge, d_times, {name: d + d_charge[name] for name, d in d_quantities.items()}


def _jump_of(sm: SymbolicModel, jumps: dict, name: str) -> float:
    """The event term of a pulse: the relation whose event time is the pulse time `name`."""
    target = ca.SX(sm.p[sm.parameters.index(name)])
    for j in range(sm.tau.numel()):
        if ca.is_equal(ca.simplify(sm.tau[j]), target, 3):
            return jumps.get(j, 0.0)
    return 0.0


def pulse_conditions(sm: SymbolicModel, problem: PulseProblem, times, quantities: dict,
                     fmu_path: Path | None) -> tuple[list[dict], dict]:
    """The optimality conditions, and the gradient data for the certificate. `fmu_path`: the
    project's build of the result's FMU for the finite-difference cross-check, or None."""
    J, d_t, d_q = train_gradient(sm, problem, times, quantities)
    T, n = problem.t_final, problem.count
    pulse = declaration(problem.model).pulse
    fd = _fmu_differences(fmu_path, problem, times, quantities) if fmu_path else None
    costate = np.concatenate([d_t[1:], *d_q.values()])
    if fd is not None:
        # a tracking optimum is interior: every difference is ~0 there (noise of 2e-7 max(1, |J|)/T,
        # measured on ding2003_tracking), so the scale is that of the KKT conditions, |J|/T
        floor = max(1.0, abs(J)) / T if problem.tracking else 1e-12
        agreement = float(np.max(np.abs(costate - fd)) / max(floor, float(np.max(np.abs(fd)))))
        conditions = [condition(
            "costate gradient = FMU finite differences",
            f"max |dJ/d(t, {', '.join(pulse.quantities)}) from the costate - central differences of the FMU| "
            "/ max |differences|" + (" (at least max(1, |J|)/T)" if problem.tracking else ""), agreement,
            GRADIENT_AGREEMENT, "relative")]
    else:
        conditions = [condition("costate gradient = FMU finite differences",
                                "not run: no build of this project matches the result's FMU", 0.0, 0.0, info=True)]
    kkt = {}
    if "times" in problem.optimize and n > 1:
        residual, multipliers, active = _time_kkt(problem, times, d_t)
        kkt.update(multipliers=multipliers.tolist(), active_gaps=active)
        conditions.append(condition(
            "KKT stationarity in the pulse times (Theorem 2.4 (2))",
            "|dJ/dt_i + mu_{i-1} - mu_i| with multipliers of the active interpulse constraints, times T/|J|",
            residual * T / max(1.0, abs(J)), PULSE_TOLERANCE, "relative"))
        conditions.append(condition(
            "multipliers of active interpulse constraints >= 0", "-min(mu) over the active constraints, times T/|J|",
            max(0.0, -float(np.min(multipliers))) * T / max(1.0, abs(J)) if len(multipliers) else 0.0,
            PULSE_TOLERANCE, "relative"))
    for name in problem.optimize:
        if name == "times":
            continue
        conditions.append(_bound_condition(problem, pulse.quantities[name], np.asarray(quantities[name], float),
                                           d_q[name], J))
    details = {
        "method": "costate backward from p(T) = grad phi over the segments between pulses (CVODES, rtol 1e-12); "
                  "gradients of Theorem 2.4 from the costate, checked against finite differences of the FMU",
        "objective": J,
        "gradient": {"times": d_t.tolist(), **{name: d.tolist() for name, d in d_q.items()},
                     "fmu_differences": None if fd is None else fd.tolist()},
        **({"kkt": kkt} if kkt else {}),
    }
    return conditions, details


def _bound_condition(problem: PulseProblem, quantity, values: np.ndarray, gradient: np.ndarray, J: float) -> dict:
    """KKT of a quantity in a box [low, high]: dJ/dq_i = 0 inside, >= 0 at high, <= 0 at low.
    The violation is measured in J per range of the quantity (for amplitudes in [0, 1], dJ/deta)."""
    low, high = problem.quantity_bounds(quantity)
    span = high - low
    residual = np.abs(gradient)
    at_high, at_low = values >= high - ACTIVE * span, values <= low + ACTIVE * span
    residual[at_high] = np.maximum(0.0, -gradient[at_high])
    residual[at_low] = np.maximum(0.0, gradient[at_low])
    if quantity.name == "amplitudes" and (low, high) == (0.0, 1.0):
        title, rule = "amplitude conditions (Theorem 2.4 (1))", "dJ/deta_i = 0 inside (0, 1), >= 0 at 1, <= 0 at 0"
    else:  # the bounds in the quantity's display unit, as the report shows them (widths in µs)
        shown, scale = quantity_display(quantity.unit)
        unit = f" {shown}" if shown else ""
        low_, high_ = f"{scale * low:g}{unit}", f"{scale * high:g}{unit}"
        title = f"{quantity.name} conditions (bounds [{scale * low:g}, {scale * high:g}]{unit})"
        rule = f"dJ/d{quantity.array}_i = 0 inside, >= 0 at {high_}, <= 0 at {low_}"
    return condition(title, f"{rule}; violation times (high - low)/|J|",
                     float(np.max(residual)) * span / max(1.0, abs(J)), PULSE_TOLERANCE, "relative")


def published_pulses(problem: PulseProblem, J: float, verdict_: str, status: str, train) -> dict | None:
    """Bakir et al.'s best published F(T) against a certified optimum over the pulse times, where
    the certified train is one of their problem's (studies.published.of_bakir_problem): beating
    it then shows the published train is not that problem's optimum. Another T, parameter or
    count, or amplitudes below 1, is another problem, of which the number says nothing."""
    if not (problem.published == "bakir" and "times" in problem.optimize and status != "evaluated"
            and of_bakir_problem(problem, *train)):
        return None
    return {"strategy": "Bakir et al., best published train (Bocop)", "F_published": BAKIR_BEST,
            "F_certified": J, "could_be_optimal": not (verdict_ == "holds" and J > BAKIR_BEST + 0.05),
            "reason": f"the certified train reaches F(T) = {J:.4f} N against {BAKIR_BEST} N"}


def _time_kkt(problem: PulseProblem, times: np.ndarray, d_t: np.ndarray):
    """Least-squares multipliers of the active constraints g_i = t_{i+1} - t_i - I_m >= 0
    (nonnegative least squares when they are not unique)."""
    n, T = problem.count, problem.t_final
    gaps = np.diff(np.concatenate([times, [T]])) - problem.min_interval
    active = [i for i in range(n) if gaps[i] <= ACTIVE]
    # maximum of J subject to g >= 0: dJ/dt + sum_i mu_i dg_i/dt = 0 with mu >= 0. Gap i (from 0)
    # runs from times[i] to times[i + 1] (or T): dg_i/dt is +1 at its end, -1 at its start.
    # Row j stands for times[j + 1] (t_1 = 0 is fixed).
    A = np.zeros((n - 1, len(active)))
    for col, i in enumerate(active):
        if i <= n - 2:
            A[i, col] += 1.0  # times[i + 1] ends gap i
        if i >= 1:
            A[i - 1, col] -= 1.0  # times[i] starts it
    grad = d_t[1:]
    if active and np.linalg.matrix_rank(A) < len(active):
        # more active gaps than free times (every gap at min_interval: the only feasible train):
        # the multipliers are not unique, and the least-squares ones may be negative where a
        # nonnegative set exists. KKT asks for one: the nonnegative least squares find it.
        from scipy.optimize import nnls

        mu, _ = nnls(A, -grad)
        residual = grad + A @ mu
    elif active:
        mu, *_ = np.linalg.lstsq(A, -grad, rcond=None)
        residual = grad + A @ mu
    else:
        mu, residual = np.zeros(0), grad
    return float(np.max(np.abs(residual))), mu, active


def _fmu_differences(fmu_path: Path, problem: PulseProblem, times, quantities: dict) -> np.ndarray:
    """dJ/d(t_2..t_n, each quantity) by central differences of the FMU's own simulation."""
    from fatigue_opt.fmu_driver import FmuFile
    from fatigue_opt.solvers.pulses import PulseShooting

    file = FmuFile(fmu_path)
    shooting = PulseShooting(file, problem)
    try:
        _, d_t, d_q = shooting.value_and_quantity_gradients(times, quantities, True, tuple(quantities))
    finally:
        shooting.close()
        file.close()
    return np.concatenate([d_t, *(d_q[name] for name in quantities)])
