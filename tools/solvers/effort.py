"""Effort problems: one declared control of the model, piecewise constant on N intervals.

Two forms of objective, both a Mayer objective w . x(T) on the FMU's running integrals:
- the thesis' integrand on ThreeCompartment (the model with schema exponents, problems.
  SCHEMA_PARAMETERS): maximize int (wA*MA^pA - wF*MF^pF - wB*B^2) dt through aP, bP and e;
- any other model: maximize sum_k w_k x_k(T), with weights on the declared objectives that are
  states (running integrals such as a = int MA dt, intI2 = int I^2 dt); a negative weight
  penalizes."""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.modelica import declaration
from fatigue_opt.problems import SCHEMA_PARAMETERS, EffortProblem
from fatigue_opt.progress import Monitor
from fatigue_opt.solvers.blas import one_blas_thread
from fatigue_opt.solvers.run import Outcome, Sample, run
from fatigue_opt.solvers.shooting import PANEL_STIFFNESS, InputShooting
from fatigue_opt.solution import Solution, effort_metrics, trapezoid_metrics

TRAJECTORY = ["MA", "MF", "Muc", "B", "a", "b", "c", "e"]
UNBOUNDED_PROBE = (0.5, 1.0, 2.0, 4.0)  # 1/s: constant negative efforts tried without a lower bound
UNBOUNDED_FACTOR = 1e3


def thesis_form(problem: EffortProblem) -> bool:
    """True for the thesis' integrand objective (ThreeCompartment's weights and exponents)."""
    return problem.model in SCHEMA_PARAMETERS


def terminal_weights(problem: EffortProblem) -> dict[str, float]:
    """The objective as weights on the FMU's running integrals at t = T."""
    w = problem.weights
    if not thesis_form(problem):
        return {name: weight for name, weight in w.items() if weight}
    return {"aP": w["MA"], "bP": -w["MF"], "e": -w["B2"]}


def model_parameters(problem: EffortProblem) -> dict:
    if not thesis_form(problem):
        return dict(problem.parameters)
    return {**problem.parameters, "pA": problem.exponents["MA"], "pF": problem.exponents["MF"]}


def trajectory_columns(problem: EffortProblem) -> list[str]:
    """The sampled columns: the thesis' set, or the control and the model's outputs."""
    if thesis_form(problem):
        return TRAJECTORY
    declared = declaration(problem.model)
    return [*declared.controls, *(o for o in declared.outputs if o not in declared.controls)]


def objective_formula(problem: EffortProblem) -> str:
    if not thesis_form(problem):
        terms = " ".join(f"{'-' if w < 0 else '+'} {'' if abs(w) == 1 else f'{abs(w):g}*'}{name}(T)"
                         for name, w in problem.weights.items() if w)
        return f"maximize {terms.removeprefix('+ ')}"
    w, p = problem.weights, problem.exponents
    terms = []
    for name, weight, power, sign in (("MA", w["MA"], p["MA"], 1), ("MF", w["MF"], p["MF"], -1),
                                      ("B", w["B2"], 2.0, -1)):
        if weight:
            coefficient = "" if weight == 1 else f"{weight:g}*"
            exponent = "" if power == 1 else f"^{power:g}"
            terms.append(("- " if sign < 0 else "+ ") + f"{coefficient}{name}{exponent}")
    text = " ".join(terms).removeprefix("+ ")
    return f"maximize int_0^{problem.t_final:g} ({text}) dt"


def solve_effort(problem: EffortProblem, fmu_path, monitor: Monitor | None = None,
                 control: np.ndarray | None = None, start: np.ndarray | None = None) -> Solution:
    """Optimize B; or, with `control` (one value per interval) or problem.fixed, evaluate it.
    `start` (1/s, one value per interval) replaces the constant problem.initial as the
    optimizer's first point (a warm start from a neighbouring problem's optimum)."""
    return run(EffortSteps(start), problem, fmu_path, monitor, control)


class EffortSteps:
    """The run steps of an effort problem: one control held constant on each interval."""

    gradient = "adjoint: Gauss collocation (order 6) on FMU directional derivatives"

    def __init__(self, start: np.ndarray | None = None):
        self.start = start

    def open(self, file: FmuFile, problem: EffortProblem) -> InputShooting:
        control = declaration(problem.model).controls[0]
        return InputShooting(file, control, problem.interval_edges(), terminal_weights(problem),
                             model_parameters(problem), problem.solver.tolerance)

    def tolerances(self, problem: EffortProblem) -> dict:
        return {"gradient_panel_h_times_A": PANEL_STIFFNESS}

    def given(self, shooting: InputShooting, problem: EffortProblem, control) -> Outcome | None:
        pinned = problem.lower if problem.lower is not None and problem.lower == problem.upper else None
        if control is None and problem.fixed is None and pinned is None:
            return None
        constant = problem.fixed if problem.fixed is not None else pinned
        declared = declaration(problem.model)
        name = declared.controls[0]
        unit, what = declared.unit(name), "effort" if thesis_form(problem) else "control"
        u = np.full(problem.intervals, constant) if control is None else np.asarray(control, float)
        if u.shape != (problem.intervals,):
            raise ValueError(f"the control has {u.size} values, the problem {problem.intervals} intervals")
        if control is not None:
            message = "the given control, evaluated without optimization"
        elif problem.fixed is not None:
            message = f"constant {what} {name} = {problem.fixed:g} {unit}, no optimization"
        else:  # L-BFGS-B has nothing to move (and returns no status then)
            message = f"lower = upper = {pinned:g} {unit} fixes {name}: nothing to optimize, evaluated"
        return Outcome(u, shooting.objective(u), "evaluated", message, {"method": "evaluation", "iterations": 0})

    def optimize(self, shooting: InputShooting, problem: EffortProblem, monitor: Monitor,
                 history: list[float]) -> Outcome:
        evidence = _probe_unbounded(shooting, problem) if problem.lower is None else None
        if evidence and evidence["unbounded"]:
            beta = evidence["efforts"][int(np.argmax(evidence["objectives"]))]
            u = np.full(problem.intervals, beta)
            message = ("the problem is unbounded without a lower bound on B: constant efforts "
                       + ", ".join(f"B = {b:g} 1/s give J = {j:.3g}" for b, j in
                                   zip(evidence["efforts"], evidence["objectives"]))
                       + " (B < 0 drives MA and MF negative); set [control] lower = 0")
            return Outcome(u, shooting.objective(u), "unbounded", message,
                           {"method": "evaluation", "iterations": 0}, evidence)
        u, value, status, message, info = _maximize(shooting, problem, monitor, history, self.start)
        return Outcome(u, value, status, message, info, evidence)

    def sample(self, shooting: InputShooting, problem: EffortProblem, outcome: Outcome) -> Sample:
        u = outcome.strategy
        trajectory = shooting.trajectory(u, trajectory_columns(problem))
        final = dict(zip(shooting.states, shooting.cs.get_real(shooting.state_refs)))
        traj = {"time": trajectory.time, **trajectory.values}
        edges = problem.interval_edges()
        extra = {"control": {"time": edges, "value": u.tolist()}}
        if thesis_form(problem):  # the thesis' metrics a, b, c and their ratios
            extra["metrics"] = effort_metrics(final["a"], final["b"], final["c"])
            extra["metrics"]["trapezoid"] = trapezoid_metrics(traj, edges, u)
        return Sample(traj, final, extra, tuple(terminal_weights(problem)))


def _maximize(shooting: InputShooting, problem: EffortProblem, monitor: Monitor, history: list[float],
              start: np.ndarray | None = None):
    n = problem.intervals
    lower = -np.inf if problem.lower is None else problem.lower
    upper = np.inf if problem.upper is None else problem.upper
    if start is not None and np.shape(start) != (n,):
        raise ValueError(f"the start has {np.size(start)} values, the problem {n} intervals")
    u0 = np.full(n, float(np.clip(problem.initial, lower, upper))) if start is None else np.clip(start, lower, upper)
    value0, gradient0 = shooting.value_and_gradient(u0)
    if not np.any(gradient0) and start is None:
        # a degenerate start: with exponents above 1, B = 0 is stationary (MA = 0, dMA^p/dMA = 0)
        u0 = np.full(n, float(np.clip(problem.initial + 1.0, lower, upper)))
        value0 = shooting.objective(u0)
    scale = max(1.0, abs(value0))
    best = {"value": -np.inf, "u": u0}

    def negative(u):
        value, gradient = shooting.value_and_gradient(u)
        if value > best["value"]:
            best.update(value=value, u=u.copy())
        return -value / scale, -gradient / scale

    def callback(intermediate_result):
        history.append(-float(intermediate_result.fun) * scale)
        monitor.iteration(problem.name, len(history), history[-1])
        if monitor.cancelled:
            raise StopIteration

    bounds = [(None if problem.lower is None else lower, None if problem.upper is None else upper)] * n
    # L-BFGS-B's algebra is a few vectors of N: BLAS threads cost it 3x the CPU (J1: 0.31 -> 0.10 s)
    with one_blas_thread():
        result = minimize(negative, u0, jac=True, method="L-BFGS-B", bounds=bounds, callback=callback,
                          options={"maxiter": problem.solver.max_iterations, "maxfun": 20 * problem.solver.max_iterations,
                                   "ftol": 1e-15, "gtol": 1e-9, "maxcor": 30})
    u = best["u"]
    value = shooting.objective(u)
    if monitor.cancelled:
        status, message = "cancelled", f"cancelled after {len(history)} iterations; the best point so far is kept"
    elif result.status == 1:
        status, message = "max_iterations", str(result.message)
    elif result.success or "ABNORMAL" in str(result.message):
        # L-BFGS-B ends in an 'abnormal' line search only when no step improves J any more
        status = "converged"
        reason = str(result.message).lower().strip().rstrip(":").strip()  # scipy >= 1.15: "ABNORMAL: "
        if reason == "abnormal":
            reason = "abnormal line search: no step improves J"
        message = f"L-BFGS-B converged after {result.nit} iterations ({reason})"
    else:
        status, message = "failed", str(result.message)
    info = {"method": "single shooting, L-BFGS-B (scipy)", "iterations": int(result.nit),
            "function_evaluations": int(result.nfev), "optimizer_message": str(result.message),
            "panels": int(shooting.panels.sum())}
    return u, value, status, message, info


def _probe_unbounded(shooting: InputShooting, problem: EffortProblem) -> dict:
    """Without B >= 0 some objectives grow without bound; constant negative efforts show it."""
    efforts, objectives = [], []
    for beta in UNBOUNDED_PROBE:
        try:
            value = shooting.objective(np.full(problem.intervals, -beta))
        except Exception:  # the FMU's integrator overflows: the growth left floating point
            break
        efforts.append(-beta)
        objectives.append(value)
    zero = shooting.objective(np.zeros(problem.intervals))
    growing = len(objectives) >= 2 and all(b > a for a, b in zip(objectives, objectives[1:]))
    unbounded = growing and objectives[-1] > zero + UNBOUNDED_FACTOR * max(1.0, abs(zero))
    return {"unbounded": bool(unbounded), "efforts": efforts, "objectives": objectives, "objective_at_zero": zero}
