"""Optimality of a sampled-data effort B(t) (piecewise constant on N intervals): the costate runs
backward from lambda(T) = grad phi; on each interval the averaged Hamiltonian gradient
g_k = int dH/dB dt must vanish, or have the sign that pushes against an active bound."""
from __future__ import annotations

import casadi as ca
import numpy as np

from fatigue_opt.problems import EffortProblem
from fatigue_opt.studies.published import THESIS_TABLE, THESIS_WEIGHTS, of_thesis_problem, thesis_metrics
from fatigue_opt.certify.conditions import CertificateError, condition
from fatigue_opt.certify.feasibility import BOUND_TOLERANCE, control_named
from fatigue_opt.certify.symbolic import Integrators, SymbolicModel, parameter_values, segment_params

# Relative first-order effect on J of the residual of eq. 18 (see _effort_scale). The optimizer
# stops where the noise of J (integrator tolerance 1e-10) hides further gains, at residuals of
# 1e-8 to 3e-7; a 1 % perturbation of an optimum gives about 1e-2.
EFFORT_TOLERANCE = 1e-5
HAMILTONIAN_TOLERANCE = 1e-7  # relative variation of H within one interval
ACTIVE = 1e-9  # 1/s: a bound this close is active


def effort_integrators(sm: SymbolicModel, problem: EffortProblem) -> Integrators:
    from fatigue_opt.solvers.effort import model_parameters

    return Integrators(sm, parameter_values(sm, model_parameters(problem)))


def effort_start(sm: SymbolicModel, problem: EffortProblem) -> np.ndarray:
    """x(0) as the Modelica start values give it (MR = 100 on XiaFreyLaw, mu = 1 on VeltinkRiener)."""
    from fatigue_opt.solvers.effort import model_parameters

    values = parameter_values(sm, model_parameters(problem))
    full = np.array([values[n] for n in sm.parameters])
    return np.array(ca.Function("x0", [sm.p], [sm.x0])(full)).ravel()


def effort_weights(sm: SymbolicModel, problem: EffortProblem) -> np.ndarray:
    from fatigue_opt.solvers.effort import terminal_weights

    w = terminal_weights(problem)
    return np.array([w.get(s, 0.0) for s in sm.states])


def effort_costate(sm: SymbolicModel, problem: EffortProblem, u: np.ndarray, ig: Integrators | None = None):
    """Forward states at checkpoints, then the costate backward with, per interval, the
    averaged Hamiltonian gradient g_k = int dH/dB dt, the range of H and the largest |dH/dB|."""
    ig = ig or effort_integrators(sm, problem)
    p = np.zeros(0)  # every parameter is fixed inside the integrators
    r = np.zeros(sm.r.numel())
    edges = np.array(problem.interval_edges())
    n, nx = problem.intervals, sm.x.numel()
    x = np.zeros((n + 1, nx))
    x[0] = effort_start(sm, problem)
    pieces = []
    for k in range(n):
        pieces.append(ig.pieces(x[k], edges[k], edges[k + 1], u[k], p, r))
        x[k + 1] = pieces[-1][1][-1]
    weights = effort_weights(sm, problem)
    lam = np.zeros((n + 1, nx))
    lam[n] = weights  # transversality: lambda(T) = grad phi
    g = np.zeros(n)
    points = []  # (interval, t, x, lambda) where H and dH/dB are evaluated: the backward grid
    for k in range(n - 1, -1, -1):
        costate = lam[k + 1]
        piece_edges, states = pieces[k]
        for j in range(len(piece_edges) - 2, -1, -1):
            a, h = piece_edges[j], piece_edges[j + 1] - piece_edges[j]
            out = np.array(ig.backward(x0=np.concatenate([states[j + 1], costate, np.zeros(ig.ntheta)]),
                                       p=segment_params(a, h, u[k], p, r))["xf"])
            costate = out[nx:2 * nx, -1]
            g[k] += out[2 * nx, -1]  # the input is the first entry of theta
            points += [(k, a + (1 - sigma) * h, out[:nx, c], out[nx:2 * nx, c]) for c, sigma in enumerate(ig.grid)]
        lam[k] = costate
    # H and dH/dB at all points in one mapped call each
    interval = np.array([q[0] for q in points])
    args = (np.array([q[1] for q in points])[None, :], np.array([q[2] for q in points]).T,
            np.array([q[3] for q in points]).T, np.atleast_2d(u[interval]), np.zeros((0, len(points))),
            np.tile(r[:, None], (1, len(points))))
    values = np.array(ig.hamiltonian.map(len(points))(*args)).ravel()
    slopes = np.abs(np.array(ig.dH_du.map(len(points))(*args))).reshape(len(points), -1).max(axis=1)
    H = np.zeros((n, 2))  # min and max of H on each interval
    dH = np.zeros(n)  # max |dH/dB| on each interval
    for k in range(n):
        on = interval == k
        H[k] = values[on].min(), values[on].max()
        dH[k] = slopes[on].max()
    return {"x": x, "lam": lam, "g": g, "H": H, "dH": dH, "J": float(weights @ x[n]), "edges": edges}


def _effort_scale(problem: EffortProblem, u: np.ndarray, J: float) -> float:
    """Turns dH/dB (J per 1/s per s) into the relative change of J when B changes by its own
    size over the whole horizon."""
    return max(1.0, float(np.max(np.abs(u)))) * problem.t_final / max(1.0, abs(J))


def effort_residuals(problem: EffortProblem, u: np.ndarray, g: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Violation of eq. 18 on each interval, in J per (1/s) per s: |g_k| in the interior, the part
    of g_k that would improve J by leaving an active bound otherwise."""
    h = np.diff(edges)
    mean = g / h
    at_lower = np.zeros_like(u, bool) if problem.lower is None else u <= problem.lower + ACTIVE
    at_upper = np.zeros_like(u, bool) if problem.upper is None else u >= problem.upper - ACTIVE
    residual = np.abs(mean)
    residual[at_lower] = np.maximum(0.0, mean[at_lower])  # only g > 0 (raise B) would improve J
    residual[at_upper] = np.maximum(0.0, -mean[at_upper])
    residual[at_lower & at_upper] = 0.0  # lower = upper: no feasible direction to improve J
    return residual


def effort_conditions(sm: SymbolicModel, problem: EffortProblem, u: np.ndarray) -> tuple[list[dict], dict]:
    """The optimality conditions, and the costate data for the certificate."""
    c = effort_costate(sm, problem, u)
    J = c["J"]
    scale = _effort_scale(problem, u, J)
    residual = effort_residuals(problem, u, c["g"], c["edges"]) * scale
    worst = int(np.argmax(residual))
    on_bound = int(np.sum((u <= (problem.lower if problem.lower is not None else -np.inf) + ACTIVE)
                          | (u >= (problem.upper if problem.upper is not None else np.inf) - ACTIVE)))
    H_scale = max(1e-12, float(np.max(np.abs(c["H"]))))
    within = float(np.max(c["H"][:, 1] - c["H"][:, 0])) / H_scale
    u_name = control_named(problem)[0]
    conditions = [
        condition("averaged Hamiltonian gradient (eq. 18)",
                  f"max over the {problem.intervals} intervals of |int dH/d{u_name} dt| / h, or its part pushing "
                  f"against an active bound ({on_bound} intervals on a bound), times |{u_name}|max*T/|J|",
                  residual[worst], EFFORT_TOLERANCE, "relative", worst_interval=worst,
                  worst_time=[float(c["edges"][worst]), float(c["edges"][worst + 1])]),
        condition("Hamiltonian constant on each interval",
                  f"max over intervals of the variation of H = lambda . f (autonomous dynamics, constant {u_name})",
                  within, HAMILTONIAN_TOLERANCE, "relative"),
        condition(f"pointwise dH/d{u_name} = 0", "how far the piecewise-constant control is from the continuous-time "
                  f"optimum: max |dH/d{u_name}| off the bounds, times |{u_name}|max*T/|J|",
                  _pointwise(problem, u, c["dH"]) * scale, 0.0, "relative", info=True),
        condition("Hamiltonian drift", "max - min of H over the horizon (jumps at the control steps vanish as "
                  "the intervals shrink)", float(np.max(c["H"]) - np.min(c["H"])) / H_scale, 0.0, "relative",
                  info=True),
    ]
    details = {
        "method": "costate lambda' = -dH/dx backward from lambda(T) = grad phi (CVODES, rtol 1e-12) on the "
                  "Modelica model through pymoca and CasADi",
        "objective": J, "gradient": c["g"].tolist(),
        "costate": {"time": c["edges"].tolist(),
                    **{f"lambda_{s}": c["lam"][:, i].tolist() for i, s in enumerate(sm.states)
                       if np.any(c["lam"][:, i] != c["lam"][-1, i])}},
    }
    return conditions, details


def _pointwise(problem: EffortProblem, u: np.ndarray, dH: np.ndarray) -> float:
    free = np.ones_like(u, bool)
    if problem.lower is not None:
        free &= u > problem.lower + ACTIVE
    if problem.upper is not None:
        free &= u < problem.upper - ACTIVE
    return float(np.max(dH[free])) if free.any() else 0.0


def published_effort(problem: EffortProblem, J: float, verdict_: str) -> dict | None:
    """A thesis row's metrics against the certified optimum: only on the thesis' problem (its
    model and parameters over T = 30 s, with the row's weights), whose metrics they are. Any
    effort of this problem is one of the thesis' (unbounded B, any profile), so a certified J
    above the row's bound shows the row is not the thesis problem's optimum."""
    name = problem.published
    if name not in THESIS_TABLE or name not in THESIS_WEIGHTS or not of_thesis_problem(problem):
        return None
    wa, wf, wb = THESIS_WEIGHTS[name]
    if (problem.weights["MA"], problem.weights["MF"], problem.weights["B2"]) != (wa, wf, wb) or \
            problem.exponents != {"MA": 1.0, "MF": 1.0}:
        return None
    m = thesis_metrics(name)
    bound = wa * m["a"] - wf * m["b"] - wb * m["c"] ** 2 / problem.t_final
    could = not (verdict_ == "holds" and J > bound + 1e-6 * max(1.0, abs(J)))
    return {"strategy": f"thesis {name} (Table {THESIS_TABLE[name][6]})", "metrics": m, "J_at_most": bound,
            "J_certified": J, "could_be_optimal": could,
            "reason": (f"its metrics give J <= wA*a - wF*b - wB*c^2/T = {bound:.6g} (int B^2 >= c^2/T), below the "
                       f"certified optimum {J:.6g}" if not could else "its metrics do not rule it out")}


def unbounded_conditions(sm: SymbolicModel, problem: EffortProblem, data: dict) -> list[dict]:
    evidence = data.get("evidence") or {}
    efforts = evidence.get("efforts", []) if isinstance(evidence, dict) else None
    if not isinstance(efforts, list) or not all(isinstance(b, (int, float)) and np.isfinite(b) for b in efforts):
        raise CertificateError("evidence.efforts: expected a list of finite efforts in 1/s")
    from fatigue_opt.solvers.effort import UNBOUNDED_FACTOR, UNBOUNDED_PROBE

    ig = effort_integrators(sm, problem)
    values = [effort_objective(sm, problem, np.full(problem.intervals, b), ig) for b in efforts]
    zero = effort_objective(sm, problem, np.zeros(problem.intervals), ig)
    growing = len(values) >= 2 and all(b > a for a, b in zip(values, values[1:]))
    # growth alone is no evidence (J1 grows from B = 0 to 0.5 and has an optimum): as the solver
    # claims it, J must leave J(B = 0) by a factor UNBOUNDED_FACTOR along feasible efforts, and
    # on a bounded control set no J is unbounded (continuous on a compact set)
    far = growing and values[-1] > zero + UNBOUNDED_FACTOR * max(1.0, abs(zero))
    lower = -np.inf if problem.lower is None else problem.lower
    upper = np.inf if problem.upper is None else problem.upper
    outside = max([0.0, *(max(lower - b, b - upper) for b in efforts)])
    # the evidence is a stored result of the solver's probe, not a choice of the file: J1 grows
    # from B = 0 to 0.5 (past the factor) although it has an optimum
    probe = [-b for b in UNBOUNDED_PROBE]
    own = len(efforts) >= 2 and [float(b) for b in efforts] == probe[:len(efforts)]
    return [condition("unbounded: the evidence is the solver's probe", f"the constant efforts must be the "
                      f"first two or more of {', '.join(f'{b:g}' for b in probe)} 1/s (those that did not overflow)",
                      0.0 if own else 1.0, 0.0),
            condition("unbounded: J grows along the evidence", "J recomputed from the Modelica source for "
                      "the constant efforts of the evidence: " + ", ".join(
                          f"B = {b:g} 1/s: J = {v:.4g}" for b, v in zip(efforts, values))
                      + f"; it must grow and exceed J(B = 0) = {zero:.4g} by {UNBOUNDED_FACTOR:g} x max(1, |J(0)|)",
                      0.0 if far else 1.0, 0.0),
            condition("unbounded: evidence within the bounds", f"largest distance of an effort of the evidence "
                      f"outside [{lower:g}, {upper:g}] 1/s", outside, BOUND_TOLERANCE, "1/s"),
            condition("unbounded: the control set is unbounded", "a bounded effort gives a bounded J",
                      0.0 if np.isinf(lower) or np.isinf(upper) else 1.0, 0.0)]


def effort_objective(sm: SymbolicModel, problem: EffortProblem, u: np.ndarray, ig: Integrators) -> float:
    r = np.zeros(sm.r.numel())
    edges = problem.interval_edges()
    x = effort_start(sm, problem)
    for k in range(problem.intervals):
        x = ig.step(x, edges[k], edges[k + 1] - edges[k], u[k], np.zeros(0), r)
    return float(effort_weights(sm, problem) @ x)
