"""Single shooting over a piecewise-constant input of an FMU, with exact-order gradients.

The objective is Mayer: J = w . x(T), a weighted sum of states at the end (the running
integrals of the model make any integral objective a Mayer one). The Co-Simulation instance
integrates the states (its own error-controlled integrator, stopping on every interval end);
the gradient comes from the costate, integrated backward by 3-stage Gauss collocation on the
states' Jacobians, which the Model Exchange instance of the same FMU gives as directional
derivatives. Collocation and quadrature have order 6; each interval is split into panels
short enough (h * |A| <= 0.25) that the gradient is accurate to about 1e-9.

The FMI call loops (forward sweep, sampling, Jacobian sweep) and the costate recursion run in
C (fmi_loops.c): one Python call per sweep instead of one per FMI call.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.solvers import fmi_loops
from fatigue_opt.solvers.fmi_loops import doubles, ints

# Gauss-Legendre collocation with three stages (order 6)
_R15 = np.sqrt(15.0)
GAUSS_C = np.array([0.5 - _R15 / 10, 0.5, 0.5 + _R15 / 10])
GAUSS_B = np.array([5 / 18, 4 / 9, 5 / 18])
GAUSS_A = np.array([[5 / 36, 2 / 9 - _R15 / 15, 5 / 36 - _R15 / 30],
                    [5 / 36 + _R15 / 24, 2 / 9, 5 / 36 - _R15 / 24],
                    [5 / 36 + _R15 / 30, 2 / 9 + _R15 / 15, 5 / 36]])
PANEL_STIFFNESS = 0.25  # largest h * |A|_inf of a collocation panel: gradient errors ~1e-9


@dataclass
class Trajectory:
    time: np.ndarray
    values: dict[str, np.ndarray]  # variable name -> samples


class InputShooting:
    """J(u) and dJ/du for one input held constant on each interval of `edges`."""

    def __init__(self, fmu: FmuFile, input_name: str, edges: list[float], terminal_weights: dict[str, float],
                 parameters: dict, tolerance: float):
        self.file = fmu
        self.edges = np.asarray(edges, dtype=float)
        self.n = len(edges) - 1
        self.input = input_name
        self.states = fmu.states
        unknown = sorted(set(terminal_weights) - set(self.states))
        if unknown:
            raise ValueError(f"the objective weights name non-states {unknown}")
        self.weights = np.array([terminal_weights.get(s, 0.0) for s in self.states])
        self.cs = fmu.open("CS", tolerance, self.edges[-1], parameters, name="shooting")
        self.me = fmu.open("ME", tolerance, self.edges[-1], parameters, name="jacobian")
        self.state_refs = self.cs.refs(self.states)
        self.input_ref = self.cs.refs([input_name])
        self.derivative_refs = self.me.refs(fmu.derivatives)
        # states no derivative depends on (running integrals) keep their terminal costate
        self.active = [i for i, s in enumerate(self.states) if fmu.depends_on(s)]
        self.passive = [i for i in range(len(self.states)) if i not in self.active]
        self.known_refs = self.me.refs([self.states[i] for i in self.active] + [input_name])
        self.panels = np.ones(self.n, dtype=int)
        self.evaluations = 0

    # -- forward (the FMI call loops run in C: fmi_loops.c) ---------------------------------

    def _sweep(self, function: str, *args):
        """Run a loop of fmi_loops.c on the CS instance; an FMI failure raises FmuError."""
        cs = self.cs
        f = cs.address
        status = getattr(fmi_loops.library(), function)(cs.c, f["fmi2DoStep"], f["fmi2SetReal"], *args)
        cs.check(status, function)

    def objective(self, u: np.ndarray) -> float:
        u = np.ascontiguousarray(u, dtype=float)
        self.cs.initialize()
        self._sweep("forward_sweep", self.input_ref[0], self.n, doubles(self.edges), doubles(u))
        self.evaluations += 1
        return float(self.weights @ self.cs.get_real(self.state_refs))

    def trajectory(self, u: np.ndarray, names: list[str], per_interval: int = 10) -> Trajectory:
        """Samples of `names` at `per_interval` points per interval (and t = 0)."""
        cs = self.cs
        u = np.ascontiguousarray(u, dtype=float)
        cs.initialize()
        refs = cs.refs(names)
        times = np.empty(self.n * per_interval + 1)
        values = np.empty((len(times), len(names)))
        self._sweep("sample_sweep", cs.address["fmi2GetReal"], self.input_ref[0], self.n, doubles(self.edges),
                    doubles(u), per_interval, refs, len(names), doubles(times), doubles(values))
        return Trajectory(times, {n: values[:, i] for i, n in enumerate(names)})

    # -- gradient -------------------------------------------------------------------------

    def value_and_gradient(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        for _ in range(4):
            value, gradient, needed = self._evaluate(np.asarray(u, dtype=float))
            if np.all(needed <= self.panels):
                break
            self.panels = np.maximum(self.panels, needed)
        return value, gradient

    def _evaluate(self, u: np.ndarray):
        cs = self.cs
        nx, s = len(self.states), len(GAUSS_C)
        u = np.ascontiguousarray(u, dtype=float)
        panels = np.ascontiguousarray(self.panels, dtype=np.intc)
        P = int(panels.sum())
        node_t, node_u, node_x = np.empty(P * s), np.empty(P * s), np.empty((P * s, nx))
        panel_of, h = np.empty(P, dtype=np.intc), np.empty(P)
        cs.initialize()
        self._sweep("node_sweep", cs.address["fmi2GetReal"], self.input_ref[0], self.n, doubles(self.edges),
                    doubles(u), ints(panels), s, doubles(GAUSS_C), self.state_refs, nx, doubles(node_t),
                    doubles(node_x), doubles(node_u), ints(panel_of), doubles(h), None)
        value = float(self.weights @ cs.get_real(self.state_refs))
        self.evaluations += 1

        # Jacobian columns at every node from the Model Exchange instance
        jac = self._jacobian_columns(node_t, node_x, node_u).reshape(P, s, nx, -1)
        a, q = self.active, self.passive
        na = len(a)
        A_aa = jac[:, :, a, :na]  # d(der x_a)/d x_a
        A_qa = jac[:, :, q, :na]  # d(der x_q)/d x_a
        f_u = jac[:, :, :, na]  # d(der x)/du

        # backward in time s = t_end - t: d(lam_a)/ds = N lam_a + d; stage i sits at node s-1-i
        lam_q = self.weights[q]
        N = np.ascontiguousarray(np.swapaxes(A_aa, -1, -2)[:, ::-1])
        d = np.ascontiguousarray(np.einsum("psqa,q->psa", A_qa, lam_q)[:, ::-1])
        f_u_rev = f_u[:, ::-1]
        fu = np.ascontiguousarray(f_u_rev[:, :, a])
        fq = np.ascontiguousarray(f_u_rev[:, :, q] @ lam_q)
        lam = self.weights[a].copy()
        per_panel = np.empty(P)
        if fmi_loops.library().costate_sweep(P, s, na, 1, doubles(GAUSS_A), doubles(GAUSS_B), doubles(N), doubles(d),
                                             doubles(fu), na, ints(np.arange(na, dtype=np.intc)),
                                             ints(np.zeros(na, dtype=np.intc)), doubles(fq), doubles(h), doubles(lam),
                                             doubles(per_panel), None):
            raise FloatingPointError(f"{self.file.path.name}: a collocation system of the costate is singular")
        gradient = np.bincount(panel_of, weights=per_panel, minlength=self.n)

        stiffness = np.abs(N).sum(axis=-1).max(axis=(1, 2)) if na else np.zeros(P)
        interval_h = np.diff(self.edges)
        needed = np.ones(self.n, dtype=int)
        np.maximum.at(needed, panel_of, np.ceil(stiffness * interval_h[panel_of] / PANEL_STIFFNESS).astype(int))
        return value, gradient, needed

    def _jacobian_columns(self, times: np.ndarray, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """d(der x)/d(active states, input) at each node, as an array (nodes, nx, knowns)."""
        me, f = self.me, self.me.address
        out = np.empty((len(times), len(self.known_refs), len(self.derivative_refs)))
        status = fmi_loops.library().jacobian_sweep(
            me.c, f["fmi2SetTime"], f["fmi2SetContinuousStates"], f["fmi2SetReal"], f["fmi2GetDirectionalDerivative"],
            len(times), doubles(times), doubles(states), states.shape[1], doubles(inputs), self.input_ref, 1,
            self.derivative_refs, len(self.derivative_refs), self.known_refs, len(self.known_refs), doubles(out))
        me.check(status, "Jacobian")
        return np.swapaxes(out, 1, 2)

    def close(self):
        self.cs.close()
        self.me.close()
