"""Pulse-train problems (Bakir et al. on DingForceFatigue, and the other Ding-family models):
the pulse times and the per-pulse quantities the model declares (amplitudes, widths,
intensities) as controls, maximizing a weighted sum of the states at the end of the train. The
optimizer sees each quantity scaled to [0, 1] by its bounds (amplitudes unchanged).

Gradients are central finite differences that reuse FMU states: the nominal run saves the
FMU state just before each pulse; a perturbed pulse only changes what follows it, so each
difference restores that state, changes the (tunable) pulse parameter and runs to the end.

A train is a set of pulses, and the FMU wants it in time order. Between its iterations SLSQP
may probe trains whose pulses have crossed (its gap constraints are not enforced at every
probe), so every evaluation puts the pulses in time order first, each keeping its amplitude,
and maps the derivatives back. For a train in order, which every feasible one is, this changes
nothing; a crossed train is evaluated as the physical train it describes. (Parametrizing by
gaps would also keep the order, but it would change SLSQP's path on the problems that solve
today, and with them their optima.)
"""
from __future__ import annotations

import os
import pickle
import threading

import numpy as np
from scipy.optimize import minimize

from fatigue_opt.fmu_driver import FmuError, FmuFile, ParameterLayout
from fatigue_opt.modelica import declaration
from fatigue_opt.problems import GAP_TOLERANCE, PulseProblem
from fatigue_opt.progress import Monitor
from fatigue_opt.solution import Solution
from fatigue_opt.solvers import blas, fmi_loops
from fatigue_opt.solvers.fmi_loops import doubles
from fatigue_opt.solvers.pulse_gradient import TrainGradient
from fatigue_opt.solvers.run import Outcome, Sample, run

TIME_STEP = 1e-6  # s, finite-difference step of a pulse time
AMPLITUDE_STEP = 1e-6  # finite-difference step of an amplitude (of a quantity, relative to its range)
# Shortest communication step asked of the FMU, relative to max(1, T): ten times the FMU's
# drift tolerance (1e-9), below which two communication points count as one.
STEP_RESOLUTION = 1e-8
REPAIR_LIMIT = 1e-6  # s per s of max(1, T): SLSQP's final train is moved onto the constraints by at most this
HEARD_AT_ONCE = 32  # messages of a start process read at one of this process's iterations (a child sends ~1)


def in_time_order(times, amplitudes):
    """(order, times, amplitudes) with the pulses sorted by time (stable: ties keep their index)."""
    times, amplitudes = np.asarray(times, float), np.asarray(amplitudes, float)
    order = np.argsort(times, kind="stable")
    return order, times[order], amplitudes[order]


def sample_times(times, t_final: float, samples: int) -> np.ndarray:
    """A grid of `samples` points on [0, T] with each pulse time in it, and a point just before
    each pulse (its left limit: Es jumps there); no two points closer than the resolution."""
    resolution = STEP_RESOLUTION * max(1.0, t_final)
    pulses = np.unique([t for t in times if 2 * resolution < t < t_final - resolution])
    grid = np.linspace(0.0, t_final, samples)
    if pulses.size:  # a grid point next to a pulse gives way to it
        grid = grid[np.abs(grid[:, None] - pulses[None, :]).min(axis=1) >= 4 * resolution]
    points = np.sort(np.concatenate([grid, pulses, pulses - 2 * resolution]))
    kept = [points[0]]
    for t in points[1:]:
        if t - kept[-1] >= resolution:  # else pulses closer than that: the FMU fires both in one step
            kept.append(t)
    kept[-1] = t_final  # the grid ends on T exactly
    return np.array(kept)


class PulseShooting:
    """Objective w . x(T) of a pulse train, and its gradient by checkpointed differences.

    A train is its times and one array per pulse quantity the model declares (amplitudes,
    widths, ...); where a call gives only times and amplitudes, the other quantities are the
    problem's (fixed or starting) values."""

    def __init__(self, fmu: FmuFile, problem: PulseProblem):
        self.file, self.problem = fmu, problem
        self.n = problem.count
        self.pulse = declaration(problem.model).pulse
        self.quantities = list(self.pulse.quantities.values())
        self.defaults = {q.name: np.array(problem.start_values(q), float) for q in self.quantities}
        self.states = fmu.states
        self.weights = np.array([problem.weights.get(s, 0.0) for s in self.states])
        # entries past n are no pulses, but the FMU sees their times as events (and refuses to move
        # pulse n once the event of entry n+1 has passed): park them after the end of the train
        unused = {self.pulse.time(i): problem.t_final + 1.0 for i in range(self.n, self.pulse.capacity)}
        base = {**problem.parameters, self.pulse.count: self.n, **unused}
        # at the default tolerance 1e-10 the differences agree with those at 1e-13 to 1e-7
        self.cs = fmu.open("CS", problem.solver.tolerance, problem.t_final, base, name="pulses")
        # a train is the base with pulse i < n's time and quantities set, as one array (_train)
        times = [self.pulse.time(i) for i in range(self.n)]
        elements = {q.name: [q.element(i) for i in range(self.n)] for q in self.quantities}
        self.layout = ParameterLayout({**base, **dict.fromkeys(times), **dict.fromkeys(sum(elements.values(), []))})
        at = {name: i for i, name in enumerate(self.layout.names)}
        self._base_values = np.array([float(base.get(name, 0.0)) for name in self.layout.names])
        self._time_at = np.array([at[name] for name in times], dtype=np.intp)
        self._quantity_at = {q: np.array([at[name] for name in names], dtype=np.intp) for q, names in elements.items()}
        self.state_refs = self.cs.refs(self.states)
        self.time_refs = [self.cs.refs([self.pulse.time(i)]) for i in range(self.n)]
        self.quantity_refs = {q.name: [self.cs.refs([q.element(i)]) for i in range(self.n)] for q in self.quantities}
        self.amplitude_refs = self.quantity_refs.get("amplitudes")
        self.evaluations = 0
        self._adjoint = None

    def values(self, amplitudes=None, others: dict | None = None) -> dict[str, np.ndarray]:
        """Every quantity of a train: the given ones, the problem's for the rest."""
        values = {**self.defaults, **{k: np.asarray(v, float) for k, v in (others or {}).items()}}
        if amplitudes is not None:
            values["amplitudes"] = np.asarray(amplitudes, float)
        return values

    def _ordered(self, times, values: dict):
        order, times = in_time_order(times, np.zeros(len(times)))[:2]
        return order, times, {k: np.asarray(v, float)[order] for k, v in values.items()}

    def _train(self, times, values: dict) -> np.ndarray:
        """The FMU's parameter values of a train (in time order), in self.layout's order."""
        train = self._base_values.copy()
        train[self._time_at] = times
        for name, at in self._quantity_at.items():
            train[at] = values[name]
        return train

    def final_state(self, times, amplitudes=None, others: dict | None = None) -> np.ndarray:
        _, times, values = self._ordered(times, self.values(amplitudes, others))
        self.cs.initialize_values(self.layout, self._train(times, values))
        self.cs.step(0.0, self.problem.t_final)
        self.evaluations += 1
        return self.cs.get_real(self.state_refs).copy()

    @property
    def adjoint(self):
        """The train's PulseAdjoint (pulse_gradient), made at first use: it also evaluates J
        when J has a running (tracking) term, on the panels its gradient uses."""
        if self._adjoint is None:
            from fatigue_opt.solvers.pulse_gradient import train_adjoint

            self._adjoint = train_adjoint(self)
        return self._adjoint

    def objective(self, times, amplitudes=None, others: dict | None = None) -> float:
        values = self.values(amplitudes, others)
        charge = self.problem.charge_term(values)[0]
        if self.problem.tracking is None:
            return float(self.weights @ self.final_state(times, None, values)) + charge
        _, times, values = self._ordered(times, values)
        self.evaluations += 1
        return self.adjoint.value(self._train(times, values)) + charge

    def value_and_gradients(self, times, amplitudes, want_times: bool, want_amplitudes: bool):
        """J and dJ/dt_i (i = 2..n), dJ/deta_i (i = 1..n) where asked for (pulse i of the
        given train, whatever its order)."""
        value, d_times, d_quantities = self.value_and_quantity_gradients(
            times, self.values(amplitudes), want_times, ("amplitudes",) if want_amplitudes else ())
        return value, d_times, d_quantities.get("amplitudes")

    def value_and_quantity_gradients(self, times, values: dict, want_times: bool, wanted: tuple = ()):
        """J, dJ/dt_i (i = 2..n) if asked for, and dJ/dq_i (i = 1..n) of each quantity named in
        `wanted` (pulse i of the given train, whatever its order)."""
        if self.problem.tracking is not None or self.problem.charge:
            return self._plain_differences(times, self.values(None, values), want_times, wanted)
        cs, T = self.cs, self.problem.t_final
        order, times, values = self._ordered(times, self.values(None, values))
        resolution = STEP_RESOLUTION * max(1.0, T)
        cs.initialize_values(self.layout, self._train(times, values))
        checkpoints, t = [], 0.0
        for i in range(self.n):
            # just before pulse i (and before t_i - h): nothing earlier depends on it
            at = max(0.0, times[i] - 2 * TIME_STEP) if i else 0.0
            if at - t >= resolution:
                cs.step(t, at - t)
                t = at
            checkpoints.append((t, cs.get_state()))
        cs.step(t, T - t)
        value = float(self.weights @ cs.get_real(self.state_refs))
        self.evaluations += 1

        def perturbed(i, refs, new):
            start, state = checkpoints[i]
            cs.set_state(state)
            cs.set_real(refs, [new])
            cs.step(start, T - start)
            self.evaluations += 1
            return float(self.weights @ cs.get_real(self.state_refs))

        def derivative(i, refs, x, step, low, high):
            if x - step >= low and x + step <= high:
                return (perturbed(i, refs, x + step) - perturbed(i, refs, x - step)) / (2 * step)
            sign = 1.0 if x + 2 * step <= high else -1.0  # one-sided, second order, at a bound
            f1, f2 = perturbed(i, refs, x + sign * step), perturbed(i, refs, x + 2 * sign * step)
            return sign * (-3 * value + 4 * f1 - f2) / (2 * step)

        # a moved pulse must not pass its neighbours: the train stays in order
        neighbours = np.append(times, T)
        back = np.empty(self.n, dtype=int)
        back[order] = np.arange(self.n)  # pulse k of the given train is pulse back[k] in time order
        d_quantities = {}
        try:
            d_times = np.array([0.0] + [derivative(i, self.time_refs[i], times[i], TIME_STEP, neighbours[i - 1],
                                                   neighbours[i + 1]) for i in range(1, self.n)]) if want_times else None
            for name in wanted:
                low, high = self.problem.quantity_bounds(self.pulse.quantities[name])
                step = quantity_step(low, high)
                d = np.array([derivative(i, self.quantity_refs[name][i], values[name][i], step,
                                         -np.inf if low is None else low, np.inf if high is None else high)
                              for i in range(self.n)])
                d_quantities[name] = d[back]
        finally:
            for _, state in checkpoints:
                cs.free_state(state)
        # the price of the pulses is constant in the train: J has it, the differences do not
        return value + self.problem.count_cost(), d_times[back][1:] if want_times else None, d_quantities

    def _plain_differences(self, times, values: dict, want_times: bool, wanted: tuple):
        """value_and_quantity_gradients by differences of whole runs: a running term depends on
        the states before a pulse too, and the charge on no state, so the checkpoints (which
        give w . x(T) alone) do not apply."""
        times, T = np.asarray(times, float), self.problem.t_final
        value = self.objective(times, None, values)

        def derivative(x, step, low, high, at):
            if x - step >= low and x + step <= high:
                return (at(x + step) - at(x - step)) / (2 * step)
            sign = 1.0 if x + 2 * step <= high else -1.0  # one-sided, second order, at a bound
            return sign * (-3 * value + 4 * at(x + sign * step) - at(x + 2 * sign * step)) / (2 * step)

        def moved_time(i):
            return lambda t: self.objective(np.where(np.arange(self.n) == i, t, times), None, values)

        def moved_quantity(name, i):
            return lambda v: self.objective(times, None, {**values, name: np.where(np.arange(self.n) == i, v,
                                                                                     values[name])})

        order = np.argsort(times, kind="stable")
        neighbours = np.append(times[order], T)
        rank = np.empty(self.n, dtype=int)
        rank[order] = np.arange(self.n)
        d_times = None
        if want_times:  # pulse i stays between its neighbours in time
            d_times = np.array([derivative(times[i], TIME_STEP, neighbours[rank[i] - 1], neighbours[rank[i] + 1],
                                           moved_time(i)) if rank[i] else 0.0 for i in range(self.n)])[1:]
        d_quantities = {}
        for name in wanted:
            low, high = self.problem.quantity_bounds(self.pulse.quantities[name])
            step = quantity_step(low, high)
            low, high = -np.inf if low is None else low, np.inf if high is None else high
            d_quantities[name] = np.array([derivative(values[name][i], step, low, high, moved_quantity(name, i))
                                           for i in range(self.n)])
        return value, d_times, d_quantities

    def trajectory(self, times, amplitudes=None, samples: int = 2001, others: dict | None = None) -> dict[str, np.ndarray]:
        """Outputs on a fine grid with every pulse time and a point just before each pulse."""
        cs, T = self.cs, self.problem.t_final
        _, times, values = self._ordered(times, self.values(amplitudes, others))
        cs.initialize_values(self.layout, self._train(times, values))
        names = trajectory_names(self.problem.model)
        refs = cs.refs(names)
        grid = sample_times(times, T, samples)
        sampled, values = np.empty(len(grid)), np.empty((len(grid), len(names)))
        cs.check(fmi_loops.library().sample_sweep(cs.c, cs.address["fmi2DoStep"], cs.address["fmi2SetReal"],
                                                  cs.address["fmi2GetReal"], 0, len(grid) - 1, doubles(grid), None,
                                                  1, refs, len(names), doubles(sampled), doubles(values)),
                 "sample_sweep")
        return {"time": grid, **{n: values[:, i] for i, n in enumerate(names)}}

    def close(self):
        self.cs.close()


def trajectory_names(model: str) -> list[str]:
    """What a pulse result samples: the declared objectives, then the other scalar outputs
    (per-pulse output arrays such as Hmed2018's lambda are left to the FMU)."""
    declared = declaration(model)
    return list(declared.objectives) + [o for o in declared.outputs if o not in declared.objectives and "[" not in o]


def quantity_step(low: float | None, high: float | None) -> float:
    """Finite-difference step of a pulse quantity: AMPLITUDE_STEP of its range (1e-6 for [0, 1])."""
    if low is None or high is None or not high > low:
        return AMPLITUDE_STEP
    return AMPLITUDE_STEP * (high - low)


def feasible_starts(problem: PulseProblem) -> list[np.ndarray]:
    """The problem's own train, then random trains with all gaps >= min_interval (seeded)."""
    n, T, gap = problem.count, problem.t_final, problem.min_interval
    starts = [np.array(problem.start_times())]
    rng = np.random.default_rng(problem.solver.seed)
    slack = T - n * gap
    while len(starts) < problem.solver.starts:
        shares = rng.dirichlet(np.ones(n))  # n gaps: n-1 between pulses, one before the end
        gaps = gap + slack * shares * (1 - 1e-9)
        starts.append(np.concatenate([[0.0], np.cumsum(gaps[:-1])]))
    return starts


def solve_pulses(problem: PulseProblem, fmu_path, monitor: Monitor | None = None,
                 train: tuple | None = None) -> Solution:
    """Optimize the train; or, with `train` = (times, amplitudes) or (times, amplitudes,
    {quantity: values}), evaluate that train (at the problem's count). With a pulse_count table
    (problem.counts) and no train: solve each count, keep the best J (which has -pulse_cost * n)."""
    if problem.counts and train is None:
        return solve_counts(problem, fmu_path, monitor)
    return run(PulseSteps(), problem, fmu_path, monitor, train)


def solve_counts(problem: PulseProblem, fmu_path, monitor: Monitor | None = None) -> Solution:
    """The outer enumeration of a pulse-count cost: the problem solved at each count n in
    problem.counts (its multi-start, from the even train), J(n) = (the objective at n) -
    pulse_cost * n; the solution of the best n, whose solver record lists every count's J and
    final weighted states and its train (solver.counts). Each count's optimum is as good as its
    multi-start; the certificate checks every count's train (its J and necessary conditions)."""
    import dataclasses

    monitor = monitor or Monitor()
    low, high = problem.counts
    solutions = []
    for n in range(low, high + 1):
        if monitor.cancelled:
            break
        solutions.append(run(PulseSteps(), dataclasses.replace(problem, count=n), fmu_path, monitor))
    finished = [s for s in solutions if s.status != "failed"] or solutions
    best = max(finished, key=lambda s: s.objective)
    # each count's train, which the certificate checks as it checks the chosen one's
    table = [{"count": s.problem.count, "objective": s.objective, "status": s.status,
              "pulse_cost": s.problem.count_cost(),
              **{name: s.final_state[name] for name in problem.weights if name in s.final_state},
              **({"pulses": {name: list(map(float, v)) for name, v in s.pulses.items()}} if s.pulses else {})}
             for s in solutions]
    wall = sum(s.solver.get("wall_time", 0.0) for s in solutions)
    best.solver = {**best.solver, "counts": table, "wall_time": wall,
                   "fmu_evaluations": sum(s.solver.get("fmu_evaluations", 0) for s in solutions)}
    best.message = f"pulse count {best.problem.count} of {low}..{high} (best J); {best.message}"
    if monitor.cancelled and best.status != "cancelled":
        best.status, best.solver["status"] = "cancelled", "cancelled"
    return best


class PulseSteps:
    """The run steps of a pulse problem: a train of pulse times and per-pulse quantities."""

    gradient = "adjoint: Gauss collocation (order 6) on the model's derivatives, with the jumps at the pulses"

    def open(self, file: FmuFile, problem: PulseProblem) -> PulseShooting:
        return PulseShooting(file, problem)

    def tolerances(self, problem: PulseProblem) -> dict:
        return {"difference_step_time": TIME_STEP, "difference_step_amplitude": AMPLITUDE_STEP}

    def given(self, shooting: PulseShooting, problem: PulseProblem, train) -> Outcome | None:
        opt_t, free = free_controls(problem)
        if train is None and (opt_t or free):
            return None
        if train is None:
            times, values = np.array(problem.start_times(), float), shooting.values()
        else:
            times = np.asarray(train[0], float)
            values = shooting.values(train[1], train[2] if len(train) > 2 else None)
        shapes = {name: v.shape for name, v in values.items()}
        if times.shape != (problem.count,) or any(shape != (problem.count,) for shape in shapes.values()):
            raise ValueError(f"the train has {times.size} times and "
                             + ", ".join(f"{int(np.prod(shape))} {name}" for name, shape in shapes.items())
                             + f", the problem {problem.count} pulses")
        message = "pulse train simulated, no optimization"
        if train is None and problem.optimizes:
            message = f"{ONE_PULSE}, so there is nothing to optimize: the train was simulated"
        return Outcome((times, values), shooting.objective(times, None, values), "evaluated", message)

    def optimize(self, shooting: PulseShooting, problem: PulseProblem, monitor: Monitor,
                 history: list[float]) -> Outcome:
        times, values, value, status, message, info = _multistart(shooting, problem, monitor, history)
        return Outcome((times, values), value, status, message, info)

    def sample(self, shooting: PulseShooting, problem: PulseProblem, outcome: Outcome) -> Sample:
        times, values = outcome.strategy
        trajectory = shooting.trajectory(times, None, others=values)
        final = dict(zip(shooting.states, shooting.final_state(times, None, values)))
        pulses = {"times": np.asarray(times).tolist(), **{k: np.asarray(v).tolist() for k, v in values.items()}}
        return Sample(trajectory, final, {"pulses": pulses})


def free_controls(problem: PulseProblem) -> tuple[bool, tuple[str, ...]]:
    """Are the times free, and which pulse quantities are? One pulse has no free time: t_1 = 0."""
    return "times" in problem.optimize and problem.count > 1, tuple(q for q in problem.optimize if q != "times")


ONE_PULSE = "one pulse sits at t_1 = 0, it has no time to optimize"


def _multistart(shooting: PulseShooting, problem: PulseProblem, monitor: Monitor, history: list[float]):
    """SLSQP from each start; a start that fails (the FMU refuses a probe, or SLSQP ends on an
    infeasible train) is recorded and the best of the others is kept. The optimizer sees each
    free quantity scaled to [0, 1] by its bounds (amplitudes as they are). Each start begins
    from the same state of the shooting (its adjoint's panels reset), so it gives the same
    train whether the starts run one after the other or on several cores (start_workers)."""
    opt_t, free = free_controls(problem)
    values0 = shooting.values()
    starts = feasible_starts(problem) if opt_t else [np.array(problem.start_times())]
    workers = start_workers(len(starts))
    # another multi-start may have them: another thread's, or one in this one's progress callback
    if workers > 1 and _Kept.lock.acquire(blocking=False):
        _Kept.owner = threading.get_ident()
        try:
            outcomes = _starts_in_processes(shooting, problem, starts, values0, monitor, history, workers)
        finally:
            _Kept.owner = None
            _Kept.lock.release()
    else:
        workers = 1
        # the adjoint's algebra is many small matrices (blas.py)
        with blas.one_blas_thread():
            outcomes = _starts_here(shooting, problem, starts, values0, monitor, history)
    runs = [o[1] for o in outcomes if o[0] == "run"]
    failures = [o[1] for o in outcomes if o[0] == "failure"]
    failed = {"failed_starts": failures} if failures else {}
    if not runs:
        times, values = starts[0], values0
        value = shooting.objective(times, None, values)
        if monitor.cancelled:
            return (times, values, value, "cancelled", "cancelled before the first start finished",
                    {"method": "SLSQP (scipy), multi-start", "starts": len(starts), "starts_finished": 0,
                     "start_processes": workers})
        return (times, values, value, "failed", f"every start failed; the starting train is kept ({failures[0]})",
                {"method": "SLSQP (scipy), multi-start", "starts": len(starts), "starts_finished": 0, **failed})
    value, times, values, result, index = max(runs, key=lambda r: r[0])
    status = "cancelled" if monitor.cancelled else ("converged" if result.success else
                                                    ("max_iterations" if result.status == 9 else "failed"))
    message = f"best of {len(runs)} starts (start {index + 1}): {result.message}"
    if failures:
        message += f"; {len(failures)} failed, first {failures[0]}"
    if "times" in problem.optimize and not opt_t:
        message = f"{ONE_PULSE}; {', '.join(free)}: {message}"
    info = {"method": "SLSQP (scipy), multi-start", "starts": len(starts), "starts_finished": len(runs),
            "iterations": int(sum(r[3].nit for r in runs)), "best_start": index + 1,
            "start_objectives": [r[0] for r in runs], "optimizer_message": str(result.message),
            "start_processes": workers, **failed}
    return times, values, value, status, message, info


def _starts_here(shooting, problem, starts, values0, monitor: Monitor, history: list[float]) -> list[tuple]:
    """The starts one after the other on this process, until a Cancel."""
    outcomes, iteration = [], 0
    for index, times0 in enumerate(starts):
        if monitor.cancelled:
            break

        def report(value, index=index):
            nonlocal iteration
            iteration += 1
            history.append(value)
            monitor.iteration(f"{problem.name} start {index + 1}/{len(starts)}", iteration, value, "")
            return not monitor.cancelled

        outcomes.append(_one_start(shooting, problem, index, times0, values0, report))
    return outcomes


def _one_start(shooting: PulseShooting, problem: PulseProblem, index: int, times0, values0: dict, report) -> tuple:
    """SLSQP from the train `times0`: ("run", (J, times, values, result, index)) or ("failure",
    message). report(J) is called at each iteration; when it returns False (Cancel), SLSQP ends
    there (scipy ends minimize on the callback's StopIteration, status 99) and the start's last
    train is kept as a run, with the others."""
    n, T = problem.count, problem.t_final
    opt_t, free = free_controls(problem)
    ranges = {name: problem.quantity_bounds(shooting.pulse.quantities[name]) for name in free}
    shooting.adjoint.reset()
    exact = TrainGradient(shooting)  # the adjoint's gradient (pulse_gradient)

    def unpack(z):
        times = np.concatenate([[0.0], z[: n - 1] * T]) if opt_t else times0
        values, at = dict(values0), n - 1 if opt_t else 0
        for name in free:
            low, high = ranges[name]
            values[name] = np.clip(low + (high - low) * z[at:at + n], low, high)  # rounding stays inside
            at += n
        return times, values

    last = {}

    def negative(z):  # line searches need values only: one run each
        last["z"], last["value"] = z.copy(), shooting.objective(*_train_of(unpack(z)))
        return -last["value"] / scale

    def negative_gradient(z):
        times, values = unpack(z)
        _, d_t, d_q = exact.value_and_quantity_gradients(times, values, opt_t, free)
        parts = ([d_t * T] if opt_t else []) + [d_q[name] * (ranges[name][1] - ranges[name][0]) for name in free]
        return -np.concatenate(parts) / scale

    def callback(z):
        same = "z" in last and np.array_equal(last["z"], z)
        if not report(last["value"] if same else shooting.objective(*_train_of(unpack(z)))):
            raise StopIteration

    z0 = np.concatenate([times0[1:] / T] if opt_t else [np.zeros(0)])
    z0 = np.concatenate([z0] + [(values0[name] - ranges[name][0]) / (ranges[name][1] - ranges[name][0])
                                for name in free])
    constraints = [_interpulse_constraint(problem, len(z0))] if opt_t else []
    bounds = [(0.0, 1.0)] * len(z0)
    try:
        scale = max(1.0, abs(shooting.objective(times0, None, values0)))
        result = minimize(negative, z0, jac=negative_gradient, method="SLSQP", bounds=bounds, constraints=constraints,
                          callback=callback, options={"maxiter": problem.solver.max_iterations, "ftol": 1e-13})
        # SLSQP may overshoot a bound by rounding
        times, values = unpack(np.clip(result.x, 0.0, 1.0) if not opt_t else
                               np.concatenate([result.x[:n - 1], np.clip(result.x[n - 1:], 0.0, 1.0)]))
        order, times, values = shooting._ordered(times, values)
        shortfall = _shortfall(problem, times)
        if GAP_TOLERANCE < shortfall <= REPAIR_LIMIT * max(1.0, T):
            times = _onto_constraints(problem, times)  # SLSQP meets constraints only to its tolerance
            shortfall = _shortfall(problem, times)
        if shortfall > GAP_TOLERANCE:
            return ("failure", f"start {index + 1}: SLSQP ended on an infeasible train (a gap {shortfall:.3g} s "
                               f"below min_interval): {result.message}")
        return ("run", (shooting.objective(times, None, values), times, values, result, index))
    except FmuError as exc:
        return ("failure", f"start {index + 1}: {exc}")


def start_workers(starts: int) -> int:
    """Processes for the multi-start: one per start up to the cores this process may use; 1
    inside a daemonic process (a Dask worker may not fork children) or where the platform
    cannot fork (the children inherit the open FMU instance)."""
    import multiprocessing

    if starts < 2 or "fork" not in multiprocessing.get_all_start_methods() or multiprocessing.current_process().daemon:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(starts, cores))


def _parent_hears_ctrl_c():
    """A start process ignores SIGINT: Ctrl-C reaches the whole process group, and the parent's
    monitor (sigint_cancels) ends the processes; each would otherwise say "interrupted" too."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _return_free_memory():
    """Give the heap's free pages back to the system before forking (glibc's malloc_trim; absent
    elsewhere): a fork copies the page tables of all that is mapped. After IPOPT at N = 3000 in
    the same process (576 MB resident), the pool of 2 processes the multi-start used before took
    44 ms instead of 14 ms to fork, use and close, 35 ms with the free pages given back (368 MB)."""
    import ctypes

    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):
        pass


class _ChildFailed(Exception):
    """What a start process raised, on its way to the caller (no except clause of a start takes it)."""

    def __init__(self, error: BaseException, where: str):
        super().__init__(error, where)
        self.error, self.where = error, where


def _shooting_key(shooting: PulseShooting) -> tuple:
    """What a start process's shooting must share with a multi-start's to run its starts: the
    FMU's absolute path and SHA-256, and the problem, pickled (a problem may hold arrays)."""
    return str(shooting.file.path.resolve()), shooting.file.sha256, pickle.dumps(shooting.problem)


class _StartProcess:
    """A forked process that runs starts of this process's multi-starts and is kept from one to
    the next (_Kept). Forked at the first, on its copy of that multi-start's shooting, it opens
    its own for another problem or FMU. Forked anew at each multi-start, it cost its fork, its
    start, its exit, and both processes' copy-on-write faults after the fork: about 17 of the
    93 ms of a steady 8-pulse solve."""

    def __init__(self, context, shooting: PulseShooting, taken):
        receive_tasks, self.tasks = context.Pipe(duplex=False)
        self.results, send_results = context.Pipe(duplex=False)
        self.process = context.Process(target=_serve, args=(receive_tasks, send_results, shooting, taken),
                                       daemon=True)
        self.process.start()
        receive_tasks.close()
        send_results.close()

    def stop(self):
        """Terminated if it still runs, and waited for; what it sent can still be read."""
        self.tasks.close()
        if self.process.is_alive():
            self.process.terminate()
        self.process.join()


class _Kept:
    """This process's start processes, the start counter they share with it, and its BLAS limit
    of one thread, held while it keeps them: more threads would spin on their cores. (Lifted
    after the first multi-start, the limit made OpenBLAS start its threads, numpy's and scipy's,
    which spun for about 30 ms each into the second.)"""
    processes: list[_StartProcess] = []
    taken = None
    pid = None  # of the process that forked them: a process forked from it has none of its own
    lock = threading.Lock()  # held by the multi-start that uses them
    owner = None  # the thread of that multi-start


def _new_lock_in_a_forked_child():  # another thread may have held it at the fork
    _Kept.lock, _Kept.owner = threading.Lock(), None


os.register_at_fork(after_in_child=_new_lock_in_a_forked_child)


def end_start_processes():
    """End the start processes this process keeps and lift its BLAS limit (see _Kept); the next
    multi-start forks new ones. At exit, multiprocessing ends them. Not from inside a
    multi-start of this thread (its progress callback): that multi-start uses them."""
    if _Kept.owner == threading.get_ident():
        raise RuntimeError("end_start_processes() inside a pulse multi-start of this thread (its progress "
                           "callback): the multi-start uses them; call it after the solve")
    with _Kept.lock:
        _end_kept()


def _end_kept():
    if _Kept.pid == os.getpid():
        for kept in _Kept.processes:
            kept.stop()
            kept.results.close()
    # else: they are the start processes of the process this one was forked from, not this one's
    if _Kept.pid is not None:
        blas.release()
    _Kept.processes, _Kept.taken, _Kept.pid = [], None, None


def _start_processes(context, shooting: PulseShooting, count: int) -> list[_StartProcess]:
    """`count` start processes: the kept ones if they are this process's, enough and alive, else
    forked now."""
    if _Kept.pid != os.getpid() or len(_Kept.processes) < count or \
            not all(kept.process.is_alive() for kept in _Kept.processes[:count]):
        _end_kept()
        _return_free_memory()
        blas.hold()  # the adjoint's algebra is many small matrices (blas.py); the processes inherit it
        _Kept.pid = os.getpid()
        _Kept.taken = context.Value("i", 0, lock=True)
        _Kept.processes = [_StartProcess(context, shooting, _Kept.taken) for _ in range(count)]
    return _Kept.processes[:count]


def _take(taken, starts: int):
    """The next start no process has taken, or None."""
    with taken.get_lock():
        index = taken.value
        taken.value += 1
    return index if index < starts else None


def _serve(tasks, send, shooting: PulseShooting, taken):
    """A start process: for each multi-start it hears of, the starts it takes, then "idle"; it
    ends when this process closes its end of the tasks, or after a failure, which it sends."""
    _parent_hears_ctrl_c()
    key = _shooting_key(shooting)
    try:
        while True:
            try:
                task_key, starts, values0 = tasks.recv()
            except EOFError:
                return
            if task_key != key:  # or a start failed on it: a refusal may leave the instance unusable
                path, sha256, problem = task_key
                if shooting is not None:
                    shooting.close()
                shooting = key = None
                try:
                    shooting = PulseShooting(FmuFile(path), pickle.loads(problem))
                except Exception:  # what that multi-start opened is not there (a file being written): its
                    pass  # process, which opened the same problem, runs the starts, as below
                if shooting is None or shooting.file.sha256 != sha256:  # the file has changed since that
                    send.send(("idle",))  # multi-start opened it: its process, which has the FMU it opened, runs them
                    continue
                key = task_key
            while (index := _take(taken, len(starts))) is not None:
                own, before = [], shooting.evaluations

                def report(value, index=index):
                    own.append(value)
                    send.send(("iteration", index, value))  # the parent's monitor hears of every iteration
                    return True  # Cancel: the parent ends this process

                outcome = _one_start(shooting, shooting.problem, index, starts[index], values0, report)
                send.send(("done", index, outcome, own, shooting.evaluations - before))
                if outcome[0] == "failure":
                    key = None
            send.send(("idle",))  # past its last take: the counter may be set for the next multi-start
    except BaseException as exc:  # to be raised in the parent, as the start's own error
        import traceback

        try:
            pickle.loads(pickle.dumps(exc))  # it reaches the parent as itself, or as its text
        except Exception:
            exc = RuntimeError(f"a start process failed: {exc!r}")
        send.send(("error", exc, traceback.format_exc()))


def _starts_in_processes(shooting, problem, starts, values0, monitor: Monitor, history: list[float],
                         workers: int) -> list[tuple]:
    """The starts on this process and workers - 1 start processes (kept, or forked on copies of
    the open FMU instance), each taking the next start no process has taken. The monitor hears
    of each iteration as it comes, and Cancel ends the start processes; the history is in start
    order, as the starts one after the other would give it."""
    import multiprocessing
    from multiprocessing.connection import wait

    context = multiprocessing.get_context("fork")
    shooting.adjoint  # made once here, not in each process
    processes = _start_processes(context, shooting, workers - 1)
    taken = _Kept.taken
    with taken.get_lock():
        taken.value = 0
    task = (_shooting_key(shooting), starts, values0)
    for kept in processes:
        kept.tasks.send(task)
    pipes = [kept.results for kept in processes]  # of the processes still running starts of this multi-start
    iteration, done, late_failures = 0, {}, []

    def tell(index, value):  # the monitor hears of every iteration, of any process, as it comes
        nonlocal iteration
        iteration += 1
        monitor.iteration(f"{problem.name} start {index + 1}/{len(starts)}", iteration, value, "")

    def take_in(message) -> bool:
        """False once the process has taken its last start of this multi-start."""
        if message[0] == "iteration":
            tell(*message[1:])
        elif message[0] == "done":
            done[message[1]] = message[2:]
        elif message[0] == "idle":
            return False
        else:  # past this process's own start, which would take an FmuError for its own failure
            raise _ChildFailed(*message[1:])
        return True

    def hear(receive):
        """At most HEARD_AT_ONCE messages a child has sent, none once cancelled; False once
        the child is idle or has ended. Bounded, so that this process goes back to its own start
        and to Cancel: a child sends faster than a slow monitor hears (the desktop tool's, while
        its window draws), and a drain until the pipe is empty could last all the child's starts."""
        for _ in range(HEARD_AT_ONCE):
            if monitor.cancelled or not receive.poll():
                return True
            try:
                message = receive.recv()
            except EOFError:
                return False
            if not take_in(message):
                return False
        return True

    def drain():
        pipes[:] = [receive for receive in pipes if hear(receive)]

    def what_is_left(receive):
        """After the child has ended: the starts it finished and this process had not yet heard
        of (a partly sent message, cut off by the end, is not one), and its failure if it sent
        one: on record with the starts, not raised, as the run ends cancelled with what it kept."""
        while receive.poll():
            try:
                message = receive.recv()
            except (EOFError, OSError):
                return
            if message[0] == "done":
                take_in(message)
            elif message[0] == "error":
                late_failures.append(f"a start process failed (heard after the Cancel): {message[1]!r}")

    finished = False
    try:
        while not monitor.cancelled and (index := _take(taken, len(starts))) is not None:  # this process's share
            own = []

            def report(value, index=index):
                own.append(value)
                tell(index, value)
                drain()
                return not monitor.cancelled

            outcome = _one_start(shooting, problem, index, starts[index], values0, report)
            done[index] = (outcome, own, 0)  # its evaluations are this shooting's already
        while pipes and not monitor.cancelled:  # the start processes' last starts
            wait(pipes, timeout=0.02)
            drain()
        if monitor.cancelled:  # the start processes end here, with their unfinished starts; their finished ones are kept
            for kept in processes:
                kept.stop()
            for receive in pipes:
                what_is_left(receive)
        elif len(done) < len(starts):
            _end_kept()
            raise RuntimeError(f"a start process ended without its start's result (exit codes "
                               f"{[kept.process.exitcode for kept in processes]})")
        else:
            finished = True
    except _ChildFailed as failed:
        raise failed.error from RuntimeError(f"in the start process:\n{failed.where}")
    finally:
        if not finished:  # a Cancel, a failure here or in a start process: none is kept
            _end_kept()
    outcomes = []
    for index in sorted(done):
        outcome, own, evaluations = done[index]
        shooting.evaluations += evaluations
        history += own
        outcomes.append(outcome)
    return outcomes + [("failure", text) for text in late_failures]


def _train_of(unpacked):
    """(times, values) as objective's arguments (times, amplitudes=None, others=values)."""
    times, values = unpacked
    return times, None, values


def _shortfall(problem: PulseProblem, times: np.ndarray) -> float:
    """How far the shortest gap (the last one to T included) falls below min_interval."""
    return float(problem.min_interval - np.diff(np.append(times, problem.t_final)).min())


def _onto_constraints(problem: PulseProblem, times: np.ndarray) -> np.ndarray:
    """The train with each gap widened to min_interval where it falls short: forward from
    t_1 = 0, then back from T (the last gap), moving each pulse as little as that needs."""
    gap, moved = problem.min_interval, np.array(times, float)
    for i in range(1, len(moved)):
        moved[i] = max(moved[i], moved[i - 1] + gap)
    end = problem.t_final
    for i in range(len(moved) - 1, 0, -1):
        moved[i] = min(moved[i], end - gap)
        end = moved[i]
    return moved


def _interpulse_constraint(problem: PulseProblem, size: int) -> dict:
    """t_{i+1} - t_i - I_m >= 0 for i = 1..n, with t_1 = 0 and t_{n+1} = T, in z = t_2..t_n / T."""
    n, T, gap = problem.count, problem.t_final, problem.min_interval
    jacobian = np.zeros((n, size))
    for i in range(n):
        if i < n - 1:
            jacobian[i, i] = T  # t_{i+2} starts gap i+1
        if i > 0:
            jacobian[i, i - 1] = -T  # t_{i+1} ends it

    def gaps(z):
        times = np.concatenate([[0.0], z[: n - 1] * T, [T]])
        return np.diff(times) - gap

    return {"type": "ineq", "fun": gaps, "jac": lambda z: jacobian}
