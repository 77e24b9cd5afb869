"""Exact gradients of a pulse train's objective J = w . x(T) + int L(t, x) dt with respect to the
pulse times and quantities, by the adjoint: one simulation instead of a difference per pulse.
L is the running reward of a tracking term, -w (x_k - target(t))^2 inside its window.

The pulse times are time events tau_j(p) of the model: between them the right-hand side
f(t, x, p, r) is smooth, with the relation values r fixed. Then

    dJ/dp = int_0^T lam' df/dp dt + sum_j dtau_j/dp . lam(tau_j)' (f(tau_j-) - f(tau_j+))

with the costate lam' = -lam' df/dx - dL/dx, lam(T) = w (the states do not jump at events, so lam is
continuous). The Co-Simulation FMU gives the states at the collocation nodes (the same
integrator as the objective); the partial derivatives df/dx, df/dp and the jumps come from the
model's Modelica source (the compiler's front end, as CasADi expressions), where p and the
relations are explicit; the costate is integrated by the 3-stage Gauss collocation of
shooting.py (fmi_loops.costate_sweep); from the FMU's sweep to the jumps, a gradient is one C
call (fmi_loops.train_gradient). Each segment between events is split into panels that
grow geometrically from the event (df/dx changes fastest just after a pulse: the Hill factor
of the force follows CN) up to h * rho(df/dx) <= PANEL_STIFFNESS (rho: spectral radius). On
the Bakir trains this agrees with differences of an independent integration to about 1e-7
relative (tests/test_pulse_gradient.py).
"""
from __future__ import annotations

import ctypes
import hashlib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from fatigue_opt import paths
from fatigue_opt.fmu_driver import ParameterLayout
from fatigue_opt.modelica import source_key
from fatigue_opt.solvers import fmi_loops
from fatigue_opt.solvers.fmi_loops import doubles, ints
from fatigue_opt.solvers.shooting import GAUSS_A, GAUSS_B, GAUSS_C, PANEL_STIFFNESS

_GAUSS = (doubles(GAUSS_A), doubles(GAUSS_B), doubles(GAUSS_C))  # addresses made once: the arrays never change
GROWTH = 1.3  # ratio of consecutive panels after an event
FIRST_PANEL = 1 / 50  # the first panel after an event, relative to the longest


class ModelDerivatives:
    """df/dx and df/dp_selected (nonzeros), f, and the event times tau(p) with dtau/dp_selected
    of a model, as compiled C built from its Modelica source once and then kept in the cache
    (paths.cache_dir) under modelica.source_key and the selection. Each is a CasADi function of
    (t, x, p, r), called at many points in one Python call (fmi_loops.casadi_sweep, and
    model_jacobians inside train_gradient). The derivatives also read the work that changes only
    with the relations (the compiler's frozen pass, fmu_build/frozen.py): computed once per group
    of nodes, they cost one exp per node instead of one per pulse slot."""

    FORMAT = "4"  # of the cached folder: bump when _build writes something else

    def __init__(self, model: str, selected: tuple[str, ...]):
        key = hashlib.sha256("\n".join([self.FORMAT, source_key(model), *selected]).encode()).hexdigest()[:16]
        folder = paths.cache_dir() / f"derivatives-{model}-{key}"
        if not (folder / "meta.json").is_file():
            _build(model, selected, folder)
        meta = json.loads((folder / "meta.json").read_text())
        self.parameters, self.defaults, self.states = meta["parameters"], meta["defaults"], meta["states"]
        self.nr, self.nsel, self.nfz = meta["nr"], len(selected), meta["nfz"]
        self.patterns = [(np.array(r, dtype=np.intc), np.array(c, dtype=np.intc)) for r, c in meta["patterns"]]
        self._library = ctypes.CDLL(str(fmi_loops.compiled(folder / "derivatives.c", f"derivatives-{model}-{key}",
                                                           ("-lm",))))
        self._functions = {}
        for name in ("derivatives", "frozen", "rhs", "events"):
            sizes = [ctypes.c_longlong() for _ in range(4)]
            getattr(self._library, f"{name}_work")(*[ctypes.byref(v) for v in sizes])
            sizes = np.array([v.value for v in sizes], dtype=np.longlong)
            self._functions[name] = (ctypes.cast(getattr(self._library, name), ctypes.c_void_p).value,
                                     sizes.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)))  # holds sizes
        self._placements, self._layouts, self.groups = {}, {}, 0
        self._index = {name: i for i, name in enumerate(self.parameters)}
        self._defaults = np.array([float(self.defaults[name]) for name in self.parameters])
        self._origin = (np.zeros(1), np.zeros((1, len(self.states))), np.zeros((1, self.nr)))  # events' t, x, r

    def _call(self, name, t, x, p, r, out0, out1):
        function, sizes = self._functions[name]
        status = fmi_loops.library().casadi_sweep(
            function, sizes, len(t), doubles(t), doubles(x), x.shape[1], doubles(p), doubles(r), r.shape[1],
            doubles(out0), out0.shape[1], doubles(out1), out1.shape[1])
        if status:
            raise FloatingPointError(f"the model's {name} failed (status {status})")

    def parameter_values(self, layout: ParameterLayout, values: np.ndarray) -> np.ndarray:
        """The parameter vector p of some parameters' values in a layout's order (defaults
        elsewhere; names that are no parameter of the model are left out)."""
        if layout.names not in self._layouts:  # by the names: the model is shared by every train of it
            index = self._index
            ours = [(index[name], i) for i, name in enumerate(layout.names) if name in index]
            self._layouts[layout.names] = (np.array([k for k, _ in ours], dtype=np.intp),
                                           np.array([i for _, i in ours], dtype=np.intp))
        into, taken = self._layouts[layout.names]
        p = self._defaults.copy()
        p[into] = values[taken]
        return p

    def events(self, p) -> tuple[np.ndarray, np.ndarray]:
        """tau(p) (nr) and dtau/dp_selected (nr, nsel)."""
        tau, dtau = np.empty((1, self.nr)), np.empty((1, self.nr * self.nsel))
        t, x, r = self._origin
        self._call("events", t, x, p, r, tau, dtau)
        return tau[0], dtau.reshape(self.nsel, self.nr).T  # CasADi's dense nonzeros are column-major

    def transposed_reversed(self, t, x, p, tau, stages: int, columns: np.ndarray):
        """At nodes t (rising, none on an event tau) of panels of `stages` Gauss nodes each, each
        panel's stages in reverse order (as costate_sweep integrates them, from the panel's end):
        (df/dx)' (panels, stages, nx, nx), and the nonzeros of df/dp in the selected `columns`
        (panels, stages, nnz) with their rows and their places in `columns` (the sparse fu of
        costate_sweep). The frozen work is computed once per group of nodes with the same
        relations (fmi_loops.model_jacobians); self.groups: how many there were."""
        count, nx = len(t), len(self.states)
        keep, rows, places = self._placement(columns)
        N, fu, groups = np.empty((count, nx, nx)), np.empty((count, len(keep))), np.zeros(1, dtype=np.intc)
        (frozen, frozen_sizes), (derivatives, sizes) = self._functions["frozen"], self._functions["derivatives"]
        (rows0, cols0), (rows1, _) = self.patterns
        status = fmi_loops.library().model_jacobians(
            frozen, frozen_sizes, derivatives, sizes, count, stages, doubles(t), doubles(x), nx,
            doubles(p), doubles(tau), self.nr, self.nfz, len(rows0), ints(rows0), ints(cols0), len(rows1), len(keep),
            ints(keep), doubles(N), doubles(fu), ints(groups))
        if status:
            raise FloatingPointError(f"the model's derivatives failed (status {status})")
        self.groups = int(groups[0])
        panels = count // stages
        return N.reshape(panels, stages, nx, nx), fu.reshape(panels, stages, -1), rows, places

    def train_arguments(self, columns) -> tuple:
        """The model's arguments of fmi_loops.train_gradient for the selected `columns`: its
        functions, the sparsity of its derivatives, the nonzeros of df/dp in those columns and
        how many columns there are."""
        key = ("train", np.asarray(columns, dtype=np.int64).tobytes())
        if key not in self._placements:
            keep, rows, places = self._placement(columns)
            (rows0, cols0), (rows1, _) = self.patterns
            self._placements[key] = (*self._functions["frozen"], *self._functions["derivatives"],
                                     *self._functions["rhs"], self.nr, self.nfz, len(rows0), ints(rows0), ints(cols0),
                                     len(rows1), len(keep), ints(keep), ints(rows), ints(places), len(columns))
        return self._placements[key]

    def _placement(self, columns):
        """The nonzeros of df/dp in the selected columns (by column, rows rising): their indices
        among df/dp's nonzeros, their rows and their places in `columns`."""
        columns = np.asarray(columns, dtype=np.int64)
        key = columns.tobytes()
        if key not in self._placements:
            if len(np.unique(columns)) < len(columns):
                raise ValueError(f"a selected column appears twice: {columns.tolist()}")
            rows1, cols1 = self.patterns[1]
            position = np.full(self.nsel, -1)
            position[columns] = np.arange(len(columns))
            keep = np.flatnonzero(position[cols1] >= 0)
            keep = keep[np.lexsort((rows1[keep], position[cols1[keep]]))]
            self._placements[key] = (keep.astype(np.intc), rows1[keep].astype(np.intc),
                                     position[cols1[keep]].astype(np.intc))
        return self._placements[key]


def _build(model: str, selected: tuple[str, ...], folder: Path):
    """Generate the C code of the derivatives, f and the events, for ModelDerivatives."""
    import casadi as ca

    from fatigue_opt.build.frozen import Freezer
    from fatigue_opt.modelica import explicit_model

    em = explicit_model(model)
    names = [v.name for v in em.parameters]
    p_sel = ca.vertcat(*[em.p[names.index(s)] for s in selected])
    args = [em.t, em.x, em.p, em.r]
    # inputs a pulse problem does not drive (Marion2013's F_load) keep their start values, as in the FMU
    dx = ca.substitute(em.dx, em.u, ca.DM([float(v.start or 0.0) for v in em.inputs])) if em.u.numel() else em.dx
    jacobians = [ca.jacobian(dx, em.x), ca.jacobian(dx, p_sel)]
    patterns = [j.sparsity().get_triplet() for j in jacobians]
    nonzeros = [ca.vertcat(*j.nonzeros()) if j.nnz() else ca.SX(0, 1) for j in jacobians]
    freezer = Freezer(em.t, ca.vertcat(em.p, em.r))
    fz, (rewritten,), fz_values, rate = freezer.finish([freezer.rewrite(em.x, ca.vertcat(*nonzeros))])
    split = nonzeros[0].numel()

    def fill(scratch: Path):
        generator = ca.CodeGenerator("derivatives.c", {"with_header": False})
        generator.add(ca.Function("derivatives", [*args, fz], [rewritten[:split], rewritten[split:]]))
        generator.add(ca.Function("frozen", [freezer.te, em.x, em.p, em.r], [fz_values, rate]))
        generator.add(ca.Function("rhs", args, [ca.densify(dx)]))
        generator.add(ca.Function("events", args, [ca.densify(em.tau), ca.densify(ca.jacobian(em.tau, p_sel))]))
        generator.generate(str(scratch) + "/")
        meta = {"parameters": names, "defaults": {v.name: float(v.start) for v in em.parameters},
                "states": [v.name for v in em.states], "nr": int(em.r.numel()), "nfz": int(fz.numel()),
                "patterns": patterns}
        (scratch / "meta.json").write_text(json.dumps(meta))

    paths.build_once(folder, "meta.json", fill)


@lru_cache(maxsize=8)
def model_derivatives(model: str, selected: tuple[str, ...], key: str) -> ModelDerivatives:
    return ModelDerivatives(model, selected)


class PulseAdjoint:
    """dJ/dp of a pulse train on a Co-Simulation instance, for the parameters `selected` (all
    entries of the pulse arrays: one compiled model whatever the count in use); `weights` is
    the objective on the FMU's states."""

    def __init__(self, cs, layout: ParameterLayout, model: str, states: list[str], weights: np.ndarray,
                 selected: list[str], t_final: float, resolution: float, tracking=None):
        self.cs, self.layout, self.T, self.resolution = cs, layout, float(t_final), resolution
        # a tracking term (problems.Tracking): its window and breakpoints are panel edges (the
        # running reward is smooth between them); its state's index in x
        self.tracking = tracking
        self.tracked = None if tracking is None else list(states).index(tracking.output)
        self.breaks = [] if tracking is None else [t for t in tracking.times if resolution < t < t_final - resolution]
        self.model = model_derivatives(model, tuple(selected), source_key(model))
        if self.model.states != list(states):
            raise ValueError(f"the FMU's states {states} are not those of the Modelica model {self.model.states}")
        self.weights = np.ascontiguousarray(weights, dtype=float)
        self.state_refs = cs.refs(states)
        f = cs.address
        self._instance = (cs.c, f["fmi2DoStep"], f["fmi2SetReal"], f["fmi2GetReal"], self.state_refs, len(states))
        self._constants = (len(GAUSS_C), *_GAUSS, doubles(self.weights), -1 if self.tracked is None else self.tracked)
        self.reset()

    def reset(self):
        """Forget the panels seen so far: a run from here does not depend on the runs before it."""
        self.longest = self.T / 8  # longest panel, shortened to PANEL_STIFFNESS / rho as rho is seen
        self._widths_for = (None, None, None)

    def gradients(self, train: np.ndarray, columns: np.ndarray) -> tuple[float, np.ndarray]:
        """J and dJ/dp for the selected parameters of index `columns`, of the train set by
        `train` (the FMU's parameter values in the layout's order, PulseShooting._train)."""
        model = self.model
        p = model.parameter_values(self.layout, train)
        tau, dtau = model.events(p)
        inside = np.flatnonzero(self._inside(tau))
        edges = self._edges(tau[inside])
        for _ in range(4):
            self.cs.initialize_values(self.layout, train)
            value, gradient, rho = self._run(p, tau, dtau[:, columns], inside, edges, columns)
            if self.longest * rho <= PANEL_STIFFNESS * (1 + 1e-9):
                break
            self.longest = PANEL_STIFFNESS / rho
        return value, gradient

    def value(self, train: np.ndarray) -> float:
        """J alone (the same panels and quadrature as gradients(), no costate)."""
        p = self.model.parameter_values(self.layout, train)
        tau = self.model.events(p)[0]
        self.cs.initialize_values(self.layout, train)
        return self._run(p, tau, None, None, self._edges(tau[self._inside(tau)]), None)[0]

    def _inside(self, tau: np.ndarray) -> np.ndarray:
        """Which events fall inside (0, T), beyond the resolution from either end."""
        return (tau > self.resolution) & (tau < self.T - self.resolution)

    def _edges(self, events) -> np.ndarray:
        """Segment edges: 0, the events inside (0, T) and the tracking breakpoints, closer ones
        merged (the FMU fires events that close in one step), T."""
        edges = [0.0]
        for t in sorted([*events, *self.breaks]):
            if t - edges[-1] >= self.resolution:
                edges.append(float(t))
        edges.append(self.T)
        return np.array(edges)

    def _panel_edges(self, edges):
        """Panels graded from each event, and the index of each segment's last panel. In each
        segment [a, b] the panel widths h_k grow from longest * FIRST_PANEL by GROWTH up to
        longest; with c_k their sums before k, panel k ends at a + c_k + h_k while c_k + 1.5 h_k
        < b - a, and the last one on b."""
        thresholds, sums = self._widths(int(np.diff(edges).max() / self.longest) + 2)
        a, b = edges[:-1], edges[1:]
        inner = np.searchsorted(thresholds, b - a)  # panels before the last, per segment
        ends = np.cumsum(inner + 1) - 1  # index of the panel that ends on b
        segment = np.repeat(np.arange(len(a)), inner + 1)
        k = np.arange(len(segment)) - np.repeat(ends - inner, inner + 1) + 1  # 1 .. inner + 1 in each segment
        out = a[segment] + sums[np.minimum(k, len(sums) - 1)]
        out[ends] = b
        return np.concatenate([[0.0], out]), ends

    def _widths(self, uniform: int):
        """c_k + 1.5 h_k and c_k of the panel widths h_k after an event: from longest * FIRST_PANEL
        by GROWTH up to longest, then at least `uniform` more of longest. Kept while the longest
        panel stays: more panels of longest at the end change no segment's panels, as long as
        every segment ends before them."""
        longest, kept = self._widths_for[0] or (None, 0)
        if longest != self.longest or kept < uniform:
            uniform = max(uniform, kept) if longest == self.longest else uniform
            graded = [self.longest * FIRST_PANEL]
            while graded[-1] < self.longest:
                graded.append(min(graded[-1] * GROWTH, self.longest))
            widths = np.concatenate([graded, np.full(uniform, self.longest)])
            sums = np.concatenate([[0.0], np.cumsum(widths)])  # c_k
            self._widths_for = ((self.longest, uniform), sums[:-1] + 1.5 * widths, sums)
        return self._widths_for[1:]

    def _run(self, p, tau, dtau, inside, edges, columns):
        """J, dJ/dp in `columns` and the largest spectral radius of df/dx on the panels where it
        may exceed their limit (else a value within it), in one C call (fmi_loops.train_gradient):
        the FMU's states at the panels' Gauss nodes, the running reward of a tracking term, df/dx
        and df/dp, the costate, and at each event inside (0, T) the jump lam(tau_j)' (f before -
        f after) dtau_j/dp at the segment edge it sits on (the running reward does not jump there:
        it depends on t and x only). J alone where columns is None.

        The spectral radii: only of the panels whose bound (fmi_loops.scaled_bounds: ||D^-1 df/dx
        D||_inf, D the states' magnitudes on the train, or that of df/dx's diagonal blocks) does
        not already keep them within PANEL_STIFFNESS / longest, at the panels' middle nodes. On
        the Ding trains it is the spectral radius 1/tau_c itself at every panel: before the second
        pulse C_N is a block of its own."""
        model, (s, *_) = self.model, self._constants
        panel_edges, ends = self._panel_edges(edges)
        P = len(panel_edges) - 1
        segments = None if self.tracking is None else np.array(
            [self.tracking.segment(a, b) for a, b in zip(panel_edges[:-1], panel_edges[1:])], dtype=float)
        nx, value, counts = len(self.state_refs), np.empty(1), np.zeros(2, dtype=np.intc)  # groups, FMI status
        limit = PANEL_STIFFNESS * (1 + 1e-9) / self.longest
        if columns is None:
            N = bound = gradient = jumps = None
            columns, inside = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.intc)
        else:
            N, bound, gradient = np.empty((P, s, nx, nx)), np.empty(P), np.empty(len(columns))
            jumps = np.ascontiguousarray(dtau[inside])
            inside = inside.astype(np.intc)
        status = fmi_loops.library().train_gradient(
            *self._instance, P, doubles(panel_edges), *self._constants,
            None if segments is None else doubles(segments), doubles(p), doubles(tau), *model.train_arguments(columns),
            len(inside), ints(inside), None if jumps is None else doubles(jumps), len(edges), doubles(edges),
            ints(ends.astype(np.intc)), self.resolution, limit, None if N is None else doubles(N),
            None if bound is None else doubles(bound), None if gradient is None else doubles(gradient),
            doubles(value), ints(counts[:1]), ints(counts[1:]))
        if status == -2:
            self.cs.check(int(counts[1]), "node_sweep")
        if status:
            raise {-1: MemoryError("the pulse costate"), -3: FloatingPointError("the model's derivatives failed"),
                   -4: FloatingPointError("a collocation system of the pulse costate is singular"),
                   -5: FloatingPointError("the model's right-hand side failed")}[status]
        if N is None:
            return float(value[0]), None, 0.0
        doubtful = N[:, s // 2][~(bound <= limit)]  # a NaN bound (0 * inf in the scaling) is doubtful too
        return float(value[0]), gradient, float(np.abs(np.linalg.eigvals(doubtful)).max()) if len(doubtful) else 0.0


def train_adjoint(shooting) -> PulseAdjoint:
    """The adjoint of a PulseShooting's train: every entry of the pulse arrays selected."""
    from fatigue_opt.solvers.pulses import STEP_RESOLUTION

    problem, pulse = shooting.problem, shooting.pulse
    slots = range(pulse.capacity)
    selected = [pulse.time(i) for i in slots] + [q.element(i) for q in shooting.quantities for i in slots]
    return PulseAdjoint(shooting.cs, shooting.layout, problem.model, shooting.states, shooting.weights, selected,
                        problem.t_final, STEP_RESOLUTION * max(1.0, problem.t_final), problem.tracking)


class TrainGradient:
    """PulseShooting.value_and_quantity_gradients by the adjoint: the same contract (pulse i of
    the given train, whatever its order; dJ/dt_1 left out), for the times and every pulse
    quantity the model declares."""

    def __init__(self, shooting):
        self.shooting, self.n = shooting, shooting.n
        self.names = [q.name for q in shooting.quantities]
        self.adjoint = shooting.adjoint

    def _columns(self, want_times: bool, wanted) -> tuple[np.ndarray, list[str]]:
        """The selected entries the costate integrates (only those asked for: each costs a column)
        and the quantities among them, in order; the times first where wanted."""
        capacity = self.shooting.pulse.capacity
        names = [name for name in self.names if name in wanted]
        blocks = ([np.arange(self.n)] if want_times else []) + \
                 [(1 + self.names.index(name)) * capacity + np.arange(self.n) for name in names]
        return (np.concatenate(blocks) if blocks else np.zeros(0, dtype=int)), names

    def value_and_quantity_gradients(self, times, values: dict, want_times: bool, wanted: tuple = ()):
        shooting, n = self.shooting, self.n
        given = shooting.values(None, values)
        order, times, values = shooting._ordered(times, given)
        columns, names = self._columns(want_times, wanted)
        value, gradient = self.adjoint.gradients(shooting._train(times, values), columns)
        shooting.evaluations += 1
        back = np.empty(n, dtype=int)
        back[order] = np.arange(n)  # pulse k of the given train is pulse back[k] in time order
        first = n if want_times else 0
        charge, d_charge = shooting.problem.charge_term(given)  # on no state: exact, in the given order
        value += charge
        d_quantities = {name: gradient[first + k * n:first + (k + 1) * n][back] + d_charge[name]
                        for k, name in enumerate(names)}
        return value, gradient[:n][back][1:] if want_times else None, d_quantities
