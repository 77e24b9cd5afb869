"""The model on the path independent of the FMU and of the optimizer: the Modelica source,
through pymoca and the compiler's front end, as CasADi expressions, and CVODES integrators of
state and costate over one segment on which the input and the relations are constant."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from fatigue_opt.modelica import explicit_model
from fatigue_opt.certify.conditions import CertificateError

# A failing integration raises (one line for the user); CasADi and SUNDIALS print nothing.
# Adams (orders up to 12) with Newton iterations, not BDF (orders up to 5): at rtol 1e-12 the
# accuracy, not stability, limits the step on these models, and the higher order takes fewer
# steps: the j1 certificate 1.52 s -> 0.57 s and its agreement 2.3e-10 -> 1.1e-10, bakir_times
# 0.81 s -> 0.33 s and 1.3e-10 -> 4.8e-11 (Newton iterations, not functional ones, where a
# model is stiffer). The trust tests of every model and problem kind pass unchanged with it.
INTEGRATOR = {"abstol": 1e-13, "reltol": 1e-12, "max_num_steps": 200000, "show_eval_warnings": False,
              "disable_internal_warnings": True, "linear_multistep_method": "adams",
              "nonlinear_solver_iteration": "newton"}
# Longest checkpoint piece, as h times the fastest decay rate of the state (-min Re eig df/dx):
# the backward pass re-integrates the state from the checkpoint at the end of each piece, and
# backward a decaying mode grows; over such a piece the integrator's error grows by about e^0.5.
# (One 30 s interval of the effort model, decay rate 1/s, gave a gradient of 0.653 for 5e-6.)
CHECKPOINT_STIFFNESS = 0.5


@dataclass
class SymbolicModel:
    name: str
    t: ca.SX
    x: ca.SX
    u: ca.SX
    p: ca.SX
    r: ca.SX
    f: ca.SX
    z: ca.SX  # exposed algebraic variables
    tau: ca.SX
    x0: ca.SX
    states: list[str]
    inputs: list[str]
    parameters: list[str]
    algebraics: list[str]
    defaults: dict[str, float]
    input_starts: dict[str, float]
    bounds: dict[str, tuple[float, float]]  # min and max the Modelica source declares (parameters, inputs)
    parameter_checks: list  # the source's asserts on parameters: (message, element, expression 1 while it holds)


@lru_cache(maxsize=4)
def symbolic_model(model: str) -> SymbolicModel:
    """The model as CasADi expressions, from modelica/ through pymoca (not from the FMU)."""
    try:
        em = explicit_model(model)
    except KeyError as exc:
        raise CertificateError(str(exc.args[0])) from None
    declared = em.parameters + em.inputs
    bounds = {v.name: (-math.inf if v.min is None else float(v.min), math.inf if v.max is None else float(v.max))
              for v in declared}
    checks = [(c.assertion.message, c.element, c.expr) for c in em.parameter_checks]
    return SymbolicModel(model, em.t, em.x, em.u, em.p, em.r, em.dx, em.z, em.tau, em.x0,
                         [v.name for v in em.states], [v.name for v in em.inputs], [v.name for v in em.parameters],
                         [v.name for v in em.algebraics], {v.name: v.start for v in em.parameters},
                         {v.name: float(v.start or 0.0) for v in em.inputs}, bounds, checks)


def parameter_values(sm: SymbolicModel, overrides: dict) -> dict[str, float]:
    unknown = set(overrides) - set(sm.parameters)
    if unknown:
        raise CertificateError(f"the problem sets parameters {sorted(unknown)} that {sm.name} does not have")
    return {n: float(overrides.get(n, sm.defaults[n])) for n in sm.parameters}


class Integrators:
    """State forward and state-costate-quadrature backward over one segment [t0, t0 + h],
    with the input, parameters and relation values held fixed (time scaled to s in [0, 1]).

    Parameters other than `sensitivities` are fixed at `values` before differentiation, so that
    CasADi simplifies, e.g., MA^pA with pA = 1 (whose symbolic second derivative is 0*inf at 0)."""

    def __init__(self, sm: SymbolicModel, values: dict[str, float], sensitivities: list[str] | None = None,
                 points: int = 3, tracked: str | None = None):
        t0, h, s = ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("s")
        nx = sm.x.numel()
        names = list(sm.inputs if sensitivities is None else sensitivities)
        free = [n for n in names if n in sm.parameters]
        fixed = [n for n in sm.parameters if n not in free]
        fixed_p = ca.vertcat(*[sm.p[sm.parameters.index(n)] for n in fixed]) if fixed else None
        fixed_v = ca.DM([values[n] for n in fixed]) if fixed else None
        f = ca.substitute(sm.f, fixed_p, fixed_v) if fixed else sm.f
        z = ca.substitute(sm.z, fixed_p, fixed_v) if fixed else sm.z
        self.free = free
        pf = ca.vertcat(*[sm.p[sm.parameters.index(n)] for n in free]) if free else ca.SX(0, 1)
        symbols = {**{n: sm.u[i] for i, n in enumerate(sm.inputs)}, **{n: pf[i] for i, n in enumerate(free)}}
        theta = ca.vertcat(*[symbols[n] for n in names]) if names else ca.SX(0, 1)
        self.sensitivities = names
        params = ca.vertcat(t0, h, sm.u, pf, sm.r)
        lam = ca.SX.sym("lam", nx)
        f_fwd = ca.substitute(f, sm.t, t0 + s * h)
        self._forward_dae = {"x": sm.x, "t": s, "p": params, "ode": h * f_fwd}
        self.forward = ca.integrator("forward", "cvodes", self._forward_dae, 0.0, 1.0, INTEGRATOR)
        self._on_grid: dict[tuple, ca.Function] = {}
        # a tracked state (a tracking term): the running reward L = -w (x_k - c0 - c1 t)^2, with
        # (w, c0, c1) given per segment after the other parameters; its integral a last state
        cost = ca.SX.sym("cost", 3 if tracked else 0)
        self.tracked = tracked

        def running(time):
            if not tracked:
                return ca.SX(0)
            return -cost[0] * (sm.x[sm.states.index(tracked)] - cost[1] - cost[2] * time) ** 2

        if tracked:
            self.forward_cost = ca.integrator(
                "forward_cost", "cvodes", {"x": ca.vertcat(sm.x, ca.SX.sym("J")), "t": s, "p": ca.vertcat(params, cost),
                                           "ode": h * ca.vertcat(f_fwd, running(t0 + s * h))}, 0.0, 1.0, INTEGRATOR)
        # backward: sigma = 1 - s runs from the end of the segment to its start
        f_bwd = ca.substitute(f, sm.t, t0 + (1 - s) * h)
        L_bwd = ca.substitute(running(sm.t), sm.t, t0 + (1 - s) * h)
        H = ca.dot(lam, f_bwd) + L_bwd
        ode = ca.vertcat(-h * f_bwd, h * ca.gradient(H, sm.x), h * ca.gradient(H, theta), h * L_bwd if tracked else ca.SX(0, 1))
        grid = list(np.linspace(0.0, 1.0, points))
        backward_x = ca.vertcat(sm.x, lam, ca.SX.sym("q", theta.numel()), ca.SX.sym("J", 1 if tracked else 0))
        self.backward = ca.integrator("backward", "cvodes", {"x": backward_x, "t": s, "p": ca.vertcat(params, cost),
                                                              "ode": ode}, 0.0, grid, INTEGRATOR)
        self.nx, self.ntheta, self.grid = nx, theta.numel(), grid
        t = ca.SX.sym("t")
        f_t = ca.substitute(f, sm.t, t)
        self.hamiltonian = ca.Function("H", [t, sm.x, lam, sm.u, pf, sm.r], [ca.dot(lam, f_t)])
        self.dH_du = ca.Function("dH_du", [t, sm.x, lam, sm.u, pf, sm.r],
                                 [ca.jacobian(ca.dot(lam, f_t), sm.u) if sm.u.numel() else ca.SX(1, 0)])
        self.dynamics = ca.Function("f", [t, sm.x, sm.u, pf, sm.r], [f_t])
        self.state_jacobian = ca.Function("A", [t, sm.x, sm.u, pf, sm.r], [ca.jacobian(f_t, sm.x)])
        self.algebraics = ca.Function("z", [t, sm.x, sm.u, pf, sm.r], [ca.substitute(z, sm.t, t)])

    def step(self, x0, t0: float, h: float, u, p, r) -> np.ndarray:
        return np.array(self.forward(x0=x0, p=segment_params(t0, h, u, p, r))["xf"]).ravel()

    def along(self, x0, t0: float, h: float, grid, u, p, r) -> np.ndarray:
        """The state at t0 + h * grid (increasing, > 0): one CVODES run with output points, shape
        (len(grid), nx). Grids are kept by their values rounded to 1e-12 (a sample moved by 1e-12 h
        changes the state by |f| 1e-12 h, far below any agreement tolerance)."""
        key = tuple(np.round(np.asarray(grid, float), 12))
        if key not in self._on_grid:
            self._on_grid[key] = ca.integrator("forward_grid", "cvodes", self._forward_dae, 0.0, list(key), INTEGRATOR)
        out = self._on_grid[key](x0=x0, p=segment_params(t0, h, u, p, r))["xf"]
        return np.array(out).T

    def pieces(self, x_a, a: float, b: float, u, p, r) -> tuple[np.ndarray, list[np.ndarray]]:
        """Checkpoints of the state over [a, b]: edges of pieces no stiffer than
        CHECKPOINT_STIFFNESS (decay rates at both ends), and the state at each edge."""
        x_b = self.step(x_a, a, b - a, u, p, r)
        rate = max(max(0.0, -float(np.min(np.linalg.eigvals(np.array(self.state_jacobian(t, x, u, p, r))).real)))
                   for t, x in ((a, x_a), (b, x_b)))
        m = max(1, int(np.ceil((b - a) * rate / CHECKPOINT_STIFFNESS)))
        if m == 1:
            return np.array([a, b]), [np.asarray(x_a, float), x_b]
        edges = np.linspace(a, b, m + 1)
        states = [np.asarray(x_a, float)]
        for s, e in zip(edges[:-1], edges[1:]):
            states.append(self.step(states[-1], s, e - s, u, p, r))
        return edges, states


def segment_params(t0, h, u, p, r, cost=()):
    """The integrators' parameters on a segment; `cost` (w, c0, c1) of a tracking term, for the
    backward and cost integrators of a tracked state only."""
    return np.concatenate([[t0, h], np.atleast_1d(u), p, r, cost])
