"""Certificates of optimality: Pontryagin-type necessary conditions checked along a result.

The check takes a path independent of the FMU and of the optimizer: the Modelica source,
through pymoca and the compiler's front end, gives the model as CasADi expressions; CasADi
differentiates them (Hamiltonian H = lambda . f, costate equations, gradients) and CVODES
integrates state and costate at tight tolerance. The FMU is used only to cross-check the
gradients by finite differences of its own simulation.

Effort problems (sampled-data control, Bakir et al. eq. 18; thesis chapters 2-3): the costate
runs backward from lambda(T) = grad phi; on each interval the averaged Hamiltonian gradient
g_k = int dH/dB dt must vanish, or have the sign that pushes against an active bound. Pulse
problems (Theorem 2.4): the costate gives the gradient of the cost with respect to every pulse
time (the jump of f at the pulse, plus the smooth dependence) and amplitude; the KKT conditions
with the interpulse and amplitude constraints must hold.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from . import paths
from .modelica import flat_model
from .problems import EffortProblem, PulseProblem
from .published import BAKIR_BEST, THESIS_TABLE, THESIS_WEIGHTS, thesis_metrics
from .results import load_result, result_problem, write_atomic

INTEGRATOR = {"abstol": 1e-13, "reltol": 1e-12, "max_num_steps": 200000}
OBJECTIVE_TOLERANCE = 1e-7  # relative: the result's J recomputed on the symbolic path
# Relative first-order effect on J of the residual of eq. 18 (see _effort_scale). The optimizer
# stops where the noise of J (integrator tolerance 1e-10) hides further gains, at residuals of
# 1e-8 to 3e-7; a 1 % perturbation of an optimum gives about 1e-2.
EFFORT_TOLERANCE = 1e-5
HAMILTONIAN_TOLERANCE = 1e-7  # relative variation of H within one interval
PULSE_TOLERANCE = 1e-5  # relative effect on J of the KKT residual (gradient * T / |J|)
GRADIENT_AGREEMENT = 1e-5  # costate gradient against finite differences of the FMU
ACTIVE = 1e-9  # s (times) or 1 (amplitudes): a constraint this close is active


class CertificateError(ValueError):
    """A result the check cannot work with."""


@dataclass
class SymbolicModel:
    name: str
    t: ca.SX
    x: ca.SX
    u: ca.SX
    p: ca.SX
    r: ca.SX
    f: ca.SX
    tau: ca.SX
    x0: ca.SX
    states: list[str]
    inputs: list[str]
    parameters: list[str]
    defaults: dict[str, float]


@lru_cache(maxsize=4)
def symbolic_model(model: str) -> SymbolicModel:
    """The model as CasADi expressions, from modelica/ through pymoca (not from the FMU)."""
    from fmu_build.explicit import make_explicit

    try:
        em = make_explicit(flat_model(model))
    except KeyError as exc:
        raise CertificateError(str(exc.args[0])) from None
    return SymbolicModel(model, em.t, em.x, em.u, em.p, em.r, em.dx, em.tau, em.x0,
                         [v.name for v in em.states], [v.name for v in em.inputs], [v.name for v in em.parameters],
                         {v.name: v.start for v in em.parameters})


class Integrators:
    """State forward and state-costate-quadrature backward over one segment [t0, t0 + h],
    with the input, parameters and relation values held fixed (time scaled to s in [0, 1]).

    Parameters other than `sensitivities` are fixed at `values` before differentiation, so that
    CasADi simplifies, e.g., MA^pA with pA = 1 (whose symbolic second derivative is 0*inf at 0)."""

    def __init__(self, sm: SymbolicModel, values: dict[str, float], sensitivities: list[str] | None = None,
                 points: int = 3):
        t0, h, s = ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("s")
        nx = sm.x.numel()
        names = list(sm.inputs if sensitivities is None else sensitivities)
        free = [n for n in names if n in sm.parameters]
        fixed = [n for n in sm.parameters if n not in free]
        f = ca.substitute(sm.f, ca.vertcat(*[sm.p[sm.parameters.index(n)] for n in fixed]),
                          ca.DM([values[n] for n in fixed])) if fixed else sm.f
        self.free = free
        pf = ca.vertcat(*[sm.p[sm.parameters.index(n)] for n in free]) if free else ca.SX(0, 1)
        symbols = {**{n: sm.u[i] for i, n in enumerate(sm.inputs)}, **{n: pf[i] for i, n in enumerate(free)}}
        theta = ca.vertcat(*[symbols[n] for n in names]) if names else ca.SX(0, 1)
        self.sensitivities = names
        params = ca.vertcat(t0, h, sm.u, pf, sm.r)
        lam = ca.SX.sym("lam", nx)
        f_fwd = ca.substitute(f, sm.t, t0 + s * h)
        self.forward = ca.integrator("forward", "cvodes", {"x": sm.x, "t": s, "p": params, "ode": h * f_fwd}, 0.0,
                                     1.0, INTEGRATOR)
        # backward: sigma = 1 - s runs from the end of the segment to its start
        f_bwd = ca.substitute(f, sm.t, t0 + (1 - s) * h)
        H = ca.dot(lam, f_bwd)
        ode = ca.vertcat(-h * f_bwd, h * ca.gradient(H, sm.x), h * ca.gradient(H, theta))
        grid = list(np.linspace(0.0, 1.0, points))
        self.backward = ca.integrator("backward", "cvodes",
                                      {"x": ca.vertcat(sm.x, lam, ca.SX.sym("q", theta.numel())), "t": s,
                                       "p": params, "ode": ode}, 0.0, grid, INTEGRATOR)
        self.nx, self.ntheta, self.grid = nx, theta.numel(), grid
        t = ca.SX.sym("t")
        f_t = ca.substitute(f, sm.t, t)
        self.hamiltonian = ca.Function("H", [t, sm.x, lam, sm.u, pf, sm.r], [ca.dot(lam, f_t)])
        self.dH_du = ca.Function("dH_du", [t, sm.x, lam, sm.u, pf, sm.r],
                                 [ca.jacobian(ca.dot(lam, f_t), sm.u) if sm.u.numel() else ca.SX(1, 0)])
        self.dynamics = ca.Function("f", [t, sm.x, sm.u, pf, sm.r], [f_t])


def _params(t0, h, u, p, r):
    return np.concatenate([[t0, h], np.atleast_1d(u), p, r])


def _condition(name, description, residual, tolerance, unit="", info=False, **extra) -> dict:
    residual = float(residual)
    verdict = "info" if info else ("holds" if residual <= tolerance else "fails")
    return {"name": name, "description": description, "residual": residual, "tolerance": float(tolerance),
            "unit": unit, "verdict": verdict, **extra}


def _verdict(conditions: list[dict]) -> str:
    return "fails" if any(c["verdict"] == "fails" for c in conditions) else "holds"


# ----------------------------------------------------------------------------------------
# effort problems


def _parameter_values(sm: SymbolicModel, overrides: dict) -> dict[str, float]:
    unknown = set(overrides) - set(sm.parameters)
    if unknown:
        raise CertificateError(f"the problem sets parameters {sorted(unknown)} that {sm.name} does not have")
    return {n: float(overrides.get(n, sm.defaults[n])) for n in sm.parameters}


def effort_integrators(sm: SymbolicModel, problem: EffortProblem) -> Integrators:
    from .effort import model_parameters

    return Integrators(sm, _parameter_values(sm, model_parameters(problem)))


def _effort_weights(sm: SymbolicModel, problem: EffortProblem) -> np.ndarray:
    from .effort import terminal_weights

    w = terminal_weights(problem)
    return np.array([w.get(s, 0.0) for s in sm.states])


def effort_costate(sm: SymbolicModel, problem: EffortProblem, u: np.ndarray, ig: Integrators | None = None):
    """Forward states at the interval edges, then the costate backward with, per interval, the
    averaged Hamiltonian gradient g_k = int dH/dB dt and H at `ig.grid` points."""
    ig = ig or effort_integrators(sm, problem)
    p = np.zeros(0)  # every parameter is fixed inside the integrators
    r = np.zeros(sm.r.numel())
    edges = np.array(problem.interval_edges())
    n, nx = problem.intervals, sm.x.numel()
    x = np.zeros((n + 1, nx))
    for k in range(n):
        h = edges[k + 1] - edges[k]
        x[k + 1] = np.array(ig.forward(x0=x[k], p=_params(edges[k], h, u[k], p, r))["xf"]).ravel()
    weights = _effort_weights(sm, problem)
    lam = np.zeros((n + 1, nx))
    lam[n] = weights  # transversality: lambda(T) = grad phi
    g = np.zeros(n)
    H = np.zeros((n, len(ig.grid)))
    dH = np.zeros((n, len(ig.grid)))
    for k in range(n - 1, -1, -1):
        h = edges[k + 1] - edges[k]
        out = np.array(ig.backward(x0=np.concatenate([x[k + 1], lam[k + 1], np.zeros(ig.ntheta)]),
                                   p=_params(edges[k], h, u[k], p, r))["xf"])
        lam[k] = out[nx:2 * nx, -1]
        g[k] = out[2 * nx, -1]  # the input is the first entry of theta
        for j, sigma in enumerate(ig.grid):
            t = edges[k] + (1 - sigma) * h
            H[k, j] = float(ig.hamiltonian(t, out[:nx, j], out[nx:2 * nx, j], u[k], p, r))
            dH[k, j] = float(ig.dH_du(t, out[:nx, j], out[nx:2 * nx, j], u[k], p, r))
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
    return residual


def certify_effort(data: dict, problem: EffortProblem) -> dict:
    sm = symbolic_model(problem.model)
    u = np.asarray(data["control"]["value"], float)
    if data["status"] == "unbounded":
        return _certify_unbounded(sm, problem, data)
    ig = effort_integrators(sm, problem)
    c = effort_costate(sm, problem, u, ig)
    J = c["J"]
    scale = _effort_scale(problem, u, J)
    residual = effort_residuals(problem, u, c["g"], c["edges"]) * scale
    worst = int(np.argmax(residual))
    on_bound = int(np.sum((u <= (problem.lower if problem.lower is not None else -np.inf) + ACTIVE)
                          | (u >= (problem.upper if problem.upper is not None else np.inf) - ACTIVE)))
    H_scale = max(1e-12, float(np.max(np.abs(c["H"]))))
    within = float(np.max(np.ptp(c["H"], axis=1))) / H_scale
    conditions = [
        _condition("objective reproduced", "J of the result recomputed from the Modelica source by CVODES",
                   abs(J - data["objective"]) / max(1.0, abs(J)), OBJECTIVE_TOLERANCE, "relative"),
        _condition("averaged Hamiltonian gradient (eq. 18)",
                   f"max over the {problem.intervals} intervals of |int dH/dB dt| / h, or its part pushing against "
                   f"an active bound ({on_bound} intervals on a bound), times |B|max*T/|J|",
                   residual[worst], EFFORT_TOLERANCE, "relative", worst_interval=worst,
                   worst_time=[float(c["edges"][worst]), float(c["edges"][worst + 1])]),
        _condition("Hamiltonian constant on each interval",
                   "max over intervals of the variation of H = lambda . f (autonomous dynamics, constant B)",
                   within, HAMILTONIAN_TOLERANCE, "relative"),
        _condition("pointwise dH/dB = 0", "how far the piecewise-constant control is from the continuous-time "
                   "optimum: max |dH/dB| off the bounds, times |B|max*T/|J|",
                   _pointwise(problem, u, c["dH"]) * scale, 0.0, "relative", info=True),
        _condition("Hamiltonian drift", "max - min of H over the horizon (jumps at the control steps vanish as "
                   "the intervals shrink)", float(np.ptp(c["H"])) / H_scale, 0.0, "relative", info=True),
    ]
    certificate = {
        "verdict": _verdict(conditions), "model": sm.name,
        "method": "costate lambda' = -dH/dx backward from lambda(T) = grad phi (CVODES, rtol 1e-12) on the "
                  "Modelica model through pymoca and CasADi",
        "conditions": conditions, "objective": J,
        "gradient": (c["g"]).tolist(),
        "costate": {"time": c["edges"].tolist(),
                    **{f"lambda_{s}": c["lam"][:, i].tolist() for i, s in enumerate(sm.states)
                       if np.any(c["lam"][:, i] != c["lam"][-1, i])}},
    }
    published = _published_effort(problem, J, certificate["verdict"])
    if published:
        certificate["published"] = published
    return certificate


def _pointwise(problem: EffortProblem, u: np.ndarray, dH: np.ndarray) -> float:
    free = np.ones_like(u, bool)
    if problem.lower is not None:
        free &= u > problem.lower + ACTIVE
    if problem.upper is not None:
        free &= u < problem.upper - ACTIVE
    return float(np.max(np.abs(dH[free]))) if free.any() else 0.0


def _published_effort(problem: EffortProblem, J: float, verdict: str) -> dict | None:
    name = problem.published
    if name not in THESIS_TABLE or name not in THESIS_WEIGHTS:
        return None
    wa, wf, wb = THESIS_WEIGHTS[name]
    if (problem.weights["MA"], problem.weights["MF"], problem.weights["B2"]) != (wa, wf, wb) or \
            problem.exponents != {"MA": 1.0, "MF": 1.0}:
        return None
    m = thesis_metrics(name)
    bound = wa * m["a"] - wf * m["b"] - wb * m["c"] ** 2 / problem.t_final
    could = not (verdict == "holds" and J > bound + 1e-6 * max(1.0, abs(J)))
    return {"strategy": f"thesis {name} (Table {THESIS_TABLE[name][6]})", "metrics": m, "J_at_most": bound,
            "J_certified": J, "could_be_optimal": could,
            "reason": (f"its metrics give J <= wA*a - wF*b - wB*c^2/T = {bound:.6g} (int B^2 >= c^2/T), below the "
                       f"certified optimum {J:.6g}" if not could else "its metrics do not rule it out")}


def _certify_unbounded(sm: SymbolicModel, problem: EffortProblem, data: dict) -> dict:
    evidence = data.get("evidence") or {}
    efforts = evidence.get("efforts", [])
    ig = effort_integrators(sm, problem)
    values = [effort_costate_objective(sm, problem, np.full(problem.intervals, b), ig) for b in efforts]
    growing = len(values) >= 2 and all(b > a for a, b in zip(values, values[1:]))
    conditions = [_condition("unbounded: J grows along the evidence", "J recomputed from the Modelica source for "
                             "the constant efforts of the evidence: " + ", ".join(
                                 f"B = {b:g} 1/s: J = {v:.4g}" for b, v in zip(efforts, values)),
                             0.0 if growing else 1.0, 0.0)]
    return {"verdict": _verdict(conditions), "model": sm.name, "conditions": conditions,
            "method": "no optimum exists: the evidence is recomputed on the symbolic path", "objective": None}


def effort_costate_objective(sm: SymbolicModel, problem: EffortProblem, u: np.ndarray, ig: Integrators) -> float:
    p = np.zeros(0)
    r = np.zeros(sm.r.numel())
    edges = problem.interval_edges()
    x = np.zeros(sm.x.numel())
    for k in range(problem.intervals):
        x = np.array(ig.forward(x0=x, p=_params(edges[k], edges[k + 1] - edges[k], u[k], p, r))["xf"]).ravel()
    return float(_effort_weights(sm, problem) @ x)


# ----------------------------------------------------------------------------------------
# pulse problems


def _pulse_parameters(sm: SymbolicModel, problem: PulseProblem, times, amplitudes) -> dict[str, float]:
    values = {**problem.parameters, "n": problem.count,
              **{f"t_pulse[{i + 1}]": t for i, t in enumerate(times)},
              **{f"eta[{i + 1}]": a for i, a in enumerate(amplitudes)}}
    return _parameter_values(sm, values)


def pulse_gradient(sm: SymbolicModel, problem: PulseProblem, times, amplitudes, ig: Integrators | None = None):
    """J = w . x(T), and dJ/dt_i, dJ/deta_i from the costate (Theorem 2.4, in general form)."""
    values = _pulse_parameters(sm, problem, times, amplitudes)
    ig = ig or pulse_integrators(sm, problem, values)
    full = np.array([values[n] for n in sm.parameters])
    p = np.array([values[n] for n in ig.free])
    tau = np.array(ca.Function("tau", [sm.p], [sm.tau])(full)).ravel()
    T = problem.t_final
    edges = sorted({0.0, T, *[t for t in tau if 0.0 < t < T]})
    nx = sm.x.numel()
    x0 = np.array(ca.Function("x0", [sm.p], [sm.x0])(full)).ravel()
    relations = lambda t: (t >= tau).astype(float)  # noqa: E731  right-continuous, as in the FMU
    xs = [x0]
    for a, b in zip(edges[:-1], edges[1:]):
        xs.append(np.array(ig.forward(x0=xs[-1], p=_params(a, b - a, [], p, relations(a)))["xf"]).ravel())
    weights = np.array([problem.weights.get(s, 0.0) for s in sm.states])
    J = float(weights @ xs[-1])
    lam = weights.copy()
    q = np.zeros(ig.ntheta)
    jumps = {}
    for k in range(len(edges) - 2, -1, -1):
        a, b = edges[k], edges[k + 1]
        out = np.array(ig.backward(x0=np.concatenate([xs[k + 1], lam, q]), p=_params(a, b - a, [], p,
                                                                               relations(a)))["xf"])[:, -1]
        lam, q = out[nx:2 * nx], out[2 * nx:]
        # a pulse switching on at t = a moves with t_i: dJ/dt_i gets lambda . (f_before - f_after)
        before, after = relations(np.nextafter(a, -np.inf)), relations(a)
        for j in np.flatnonzero(after != before):
            f_before = np.array(ig.dynamics(a, xs[k], [], p, before)).ravel()
            f_after = np.array(ig.dynamics(a, xs[k], [], p, after)).ravel()
            jumps[j] = float(lam @ (f_before - f_after))
    index = {name: i for i, name in enumerate(ig.sensitivities)}
    d_times = np.array([q[index[f"t_pulse[{i + 1}]"]] + _jump_of(sm, jumps, i) for i in range(problem.count)])
    d_amps = np.array([q[index[f"eta[{i + 1}]"]] for i in range(problem.count)])
    return J, d_times, d_amps


def _jump_of(sm: SymbolicModel, jumps: dict, pulse: int) -> float:
    """The event term of pulse `pulse`: the relation whose event time is t_pulse[pulse + 1]."""
    name = f"t_pulse[{pulse + 1}]"
    target = ca.SX(sm.p[sm.parameters.index(name)])
    for j in range(sm.tau.numel()):
        if ca.is_equal(ca.simplify(sm.tau[j]), target, 3):
            return jumps.get(j, 0.0)
    return 0.0


def pulse_integrators(sm: SymbolicModel, problem: PulseProblem, values: dict) -> Integrators:
    """Integrators whose pulse times and amplitudes stay symbolic (fixed values elsewhere)."""
    count = problem.count
    return Integrators(sm, values, [f"t_pulse[{i + 1}]" for i in range(count)] + [f"eta[{i + 1}]" for i in range(count)])


def certify_pulses(data: dict, problem: PulseProblem) -> dict:
    sm = symbolic_model(problem.model)
    times = np.asarray(data["pulses"]["times"], float)
    amps = np.asarray(data["pulses"]["amplitudes"], float)
    J, d_t, d_a = pulse_gradient(sm, problem, times, amps)
    T, n = problem.t_final, problem.count
    fd = _fmu_differences(problem, times, amps, data)
    costate = np.concatenate([d_t[1:], d_a])
    agreement = float(np.max(np.abs(costate - fd)) / max(1e-12, float(np.max(np.abs(fd))))) if fd is not None else 0.0
    conditions = [
        _condition("objective reproduced", "J of the result recomputed from the Modelica source by CVODES",
                   abs(J - data["objective"]) / max(1.0, abs(J)), OBJECTIVE_TOLERANCE, "relative"),
        _condition("costate gradient = FMU finite differences",
                   "max |dJ/d(t, eta) from the costate - central differences of the FMU| / max |differences|",
                   agreement, GRADIENT_AGREEMENT, "relative"),
    ]
    kkt = {}
    if "times" in problem.optimize and n > 1:
        residual, multipliers, active = _time_kkt(problem, times, d_t)
        kkt.update(multipliers=multipliers.tolist(), active_gaps=active)
        conditions.append(_condition(
            "KKT stationarity in the pulse times (Theorem 2.4 (2))",
            "|dJ/dt_i + mu_{i-1} - mu_i| with multipliers of the active interpulse constraints, times T/|J|",
            residual * T / max(1.0, abs(J)), PULSE_TOLERANCE, "relative"))
        conditions.append(_condition(
            "multipliers of active interpulse constraints >= 0", "-min(mu) over the active constraints, times T/|J|",
            max(0.0, -float(np.min(multipliers))) * T / max(1.0, abs(J)) if len(multipliers) else 0.0,
            PULSE_TOLERANCE, "relative"))
    if "amplitudes" in problem.optimize:
        residual = np.abs(d_a)
        residual[amps >= 1 - ACTIVE] = np.maximum(0.0, -d_a[amps >= 1 - ACTIVE])
        residual[amps <= ACTIVE] = np.maximum(0.0, d_a[amps <= ACTIVE])
        conditions.append(_condition(
            "amplitude conditions (Theorem 2.4 (1))", "dJ/deta_i = 0 inside (0, 1), >= 0 at 1, <= 0 at 0; "
            "violation times 1/|J|", float(np.max(residual)) / max(1.0, abs(J)), PULSE_TOLERANCE, "relative"))
    certificate = {
        "verdict": _verdict(conditions), "model": sm.name,
        "method": "costate backward from p(T) = grad phi over the segments between pulses (CVODES, rtol 1e-12); "
                  "gradients of Theorem 2.4 from the costate, checked against finite differences of the FMU",
        "conditions": conditions, "objective": J,
        "gradient": {"times": d_t.tolist(), "amplitudes": d_a.tolist(),
                     "fmu_differences": None if fd is None else fd.tolist()},
        **({"kkt": kkt} if kkt else {}),
    }
    if (problem.published == "bakir" and problem.weights == {"F": 1.0} and problem.count == 8
            and "times" in problem.optimize and data["status"] != "evaluated"):
        certificate["published"] = {"strategy": "Bakir et al., best published train (Bocop)", "F_published": BAKIR_BEST,
                                    "F_certified": J, "could_be_optimal": not (certificate["verdict"] == "holds"
                                                                               and J > BAKIR_BEST + 0.05),
                                    "reason": f"the certified train reaches F(T) = {J:.4f} N against {BAKIR_BEST} N"}
    return certificate


def _time_kkt(problem: PulseProblem, times: np.ndarray, d_t: np.ndarray):
    """Least-squares multipliers of the active constraints g_i = t_{i+1} - t_i - I_m >= 0."""
    n, T = problem.count, problem.t_final
    gaps = np.diff(np.concatenate([times, [T]])) - problem.min_interval
    active = [i for i in range(n) if gaps[i] <= ACTIVE]
    # stationarity for t_j, j = 2..n: dJ/dt_j + mu_{j-1} - mu_j = 0 (gap j-1 ends at t_j, gap j starts there)
    A = np.zeros((n - 1, len(active)))
    for col, i in enumerate(active):
        if i >= 1:
            A[i - 1, col] -= 1.0  # gap i starts at times[i] (row i - 1): dg_i/dt = -1
        if i <= n - 2:
            A[i, col] += 1.0  # gap i ends at times[i + 1] (row i): dg_i/dt = +1
    grad = d_t[1:]
    if active:
        mu, *_ = np.linalg.lstsq(A, -grad, rcond=None)
        residual = grad + A @ mu
    else:
        mu, residual = np.zeros(0), grad
    return float(np.max(np.abs(residual))), mu, active


def _fmu_differences(problem: PulseProblem, times, amps, data) -> np.ndarray | None:
    """dJ/d(t_2..t_n, eta) by central differences of the FMU's own simulation."""
    from .fmu_driver import FmuFile
    from .pulses import PulseShooting

    fmu_path = Path(data.get("solver", {}).get("fmu") or paths.fmu_path(problem.model))
    if not fmu_path.is_file():  # the FMU the result came from, else the default build
        fmu_path = paths.fmu_path(problem.model)
        if not fmu_path.is_file():
            return None
    file = FmuFile(fmu_path)
    shooting = PulseShooting(file, problem)
    try:
        _, d_t, d_a = shooting.value_and_gradients(times, amps, True, True)
    finally:
        shooting.close()
        file.close()
    return np.concatenate([d_t, d_a])


# ----------------------------------------------------------------------------------------
# entry points


def certify_result(data: dict) -> dict:
    try:
        problem = result_problem(data)
    except ValueError as exc:
        raise CertificateError(str(exc)) from None
    if isinstance(problem, EffortProblem):
        return certify_effort(data, problem)
    return certify_pulses(data, problem)


def certify_file(path: str | Path, write: bool = True) -> dict:
    """Check a result file; with `write`, add the certificate to it (atomically)."""
    data = load_result(path)
    certificate = certify_result(data)
    if write:
        data["certificate"] = certificate
        write_atomic(Path(path), json.dumps(data, indent=1, allow_nan=False, default=_plain_number))
    return certificate


def _plain_number(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(type(value))


def format_certificate(certificate: dict) -> str:
    lines = [f"necessary conditions ({certificate['model']}): {certificate['verdict'].upper()}"]
    for c in certificate["conditions"]:
        mark = {"holds": "ok  ", "fails": "FAIL", "info": "info"}[c["verdict"]]
        bound = f" (tolerance {c['tolerance']:.1e})" if c["verdict"] != "info" else ""
        lines.append(f"  [{mark}] {c['name']}: residual {c['residual']:.3e}{bound}")
    published = certificate.get("published")
    if published:
        lines.append(f"  published: {published['strategy']}: "
                     f"{'could be optimal' if published['could_be_optimal'] else 'cannot be optimal'}: "
                     f"{published['reason']}")
    return "\n".join(lines)

