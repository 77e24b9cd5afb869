"""Is the stored strategy one the problem allows? Checked before any optimality condition.

Two kinds of failure (see tools/certify/__init__.py): values outside the model's own domain
(the min/max and the asserts on parameters of the Modelica source) make the file broken;
values inside it that violate a constraint of the problem make the result wrong."""
from __future__ import annotations

import casadi as ca
import numpy as np

from fatigue_opt.modelica import declaration
from fatigue_opt.problems import EffortProblem, PulseProblem
from fatigue_opt.certify.conditions import CertificateError, condition
from fatigue_opt.certify.symbolic import SymbolicModel

# Optimizers keep bounds exactly (L-BFGS-B projects onto them, pulse times are fixed as given);
# SLSQP meets the interpulse constraints to rounding (measured: 8e-15 s on a 40-pulse train with
# 21 active gaps). Beyond these the strategy is infeasible.
BOUND_TOLERANCE = 1e-12  # 1/s, 1
TIME_TOLERANCE = 1e-10  # s


def check_domain(sm: SymbolicModel, values: dict[str, np.ndarray | float], source: str,
                 full_parameters: dict[str, float] | None = None):
    """CertificateError for a value outside the min/max the Modelica source declares, or for a
    parameter set that breaks one of its asserts (e.g. pulse times that decrease)."""
    for name, value in values.items():
        low, high = sm.bounds[name]
        array = np.atleast_1d(np.asarray(value, float))
        bad = np.flatnonzero((array < low) | (array > high))
        if bad.size:
            k = int(bad[0])
            where = f"{name}[{k}]" if array.size > 1 else name
            raise CertificateError(f"{source}: {where} = {float(array[k])!r} is outside the domain [{low}, {high}] the "
                                   f"model {sm.name} declares")
    if full_parameters is not None and sm.parameter_checks:
        p = np.array([full_parameters[n] for n in sm.parameters])
        for message, element, expr in sm.parameter_checks:
            if float(ca.Function("check", [sm.p], [expr])(p)) < 0.5:
                index = element[element.find("["):] if "[" in element else ""
                raise CertificateError(f"{source}: the strategy breaks the model's assert{' ' + index if index else ''}: "
                                       f"{message}")


def control_named(problem: EffortProblem) -> tuple[str, str]:
    """The name and unit of the effort problem's control, as its model declares them (B in 1/s
    on ThreeCompartment, TL on XiaFreyLaw, I in A on VeltinkRiener)."""
    from fatigue_opt.modelica import declaration

    declared = declaration(problem.model)
    name = declared.controls[0]
    return name, declared.unit(name) or "1"


def effort_constraints(problem: EffortProblem, u: np.ndarray) -> list[dict]:
    lower = -np.inf if problem.lower is None else problem.lower
    upper = np.inf if problem.upper is None else problem.upper
    violation = np.maximum(lower - u, u - upper)
    worst = int(np.argmax(violation))
    name, unit = control_named(problem)
    conditions = [condition(
        "effort within the bounds", f"largest distance of {name} outside [{lower:g}, {upper:g}] {unit} over the "
        f"{problem.intervals} intervals (worst: interval {worst}, {name} = {u[worst]:.6g})",
        max(0.0, float(violation[worst])), BOUND_TOLERANCE, unit)]
    if problem.fixed is not None:
        distance = np.abs(u - problem.fixed)
        worst = int(np.argmax(distance))
        conditions.append(condition(
            "effort as the problem fixes it", f"max |{name} - {problem.fixed:g}| over the intervals (worst: interval "
            f"{worst}, {name} = {u[worst]:.6g})", float(distance[worst]), BOUND_TOLERANCE, unit))
    return conditions


def pulse_constraints(problem: PulseProblem, times: np.ndarray, quantities: dict) -> list[dict]:
    T, gap = problem.t_final, problem.min_interval
    gaps = np.diff(np.append(times, T))
    worst = int(np.argmin(gaps))
    between = f"pulses {worst + 1} and {worst + 2}" if worst < problem.count - 1 else f"pulse {worst + 1} and T"
    conditions = [
        condition("first pulse at t = 0", f"|t_1| (t_1 = {times[0]:.6g} s)", abs(float(times[0])), TIME_TOLERANCE,
                  "s"),
        condition("interpulse gaps >= min_interval", f"min_interval - smallest gap, also from the last pulse to "
                  f"T = {T:g} s (worst: {between}, {gaps[worst]:.6g} s apart, min_interval {gap:g} s)",
                  max(0.0, gap - float(gaps[worst])), TIME_TOLERANCE, "s"),
    ]
    if "times" not in problem.optimize:
        conditions.append(_fixed("pulse times as the problem fixes them", times, problem.start_times(), "s"))
    pulse = declaration(problem.model).pulse
    for name, quantity in pulse.quantities.items():
        stored = np.asarray(quantities[name], float)
        if name not in problem.optimize:
            conditions.append(_fixed(f"pulse {name} as the problem fixes them", stored, problem.start_values(quantity),
                                     quantity.unit or "1"))
        elif name in problem.bounds:  # narrower than the Modelica min/max, which check_domain holds
            low, high = problem.bounds[name]
            violation = np.maximum(low - stored, stored - high)
            worst = int(np.argmax(violation))
            conditions.append(condition(
                f"pulse {name} within the bounds", f"largest distance outside [{low:g}, {high:g}] (worst: pulse "
                f"{worst + 1}, {stored[worst]:.9g})", max(0.0, float(violation[worst])),
                BOUND_TOLERANCE * (high - low) if high > low else BOUND_TOLERANCE, quantity.unit or "1"))
    return conditions


def _fixed(name: str, stored: np.ndarray, fixed: list[float], unit: str) -> dict:
    distance = np.abs(stored - np.asarray(fixed, float))
    worst = int(np.argmax(distance))
    # a fixed value is stored as given: times to TIME_TOLERANCE, others to BOUND_TOLERANCE of their size
    tolerance = TIME_TOLERANCE if unit == "s" else BOUND_TOLERANCE * max(1.0, float(np.max(np.abs(fixed))))
    return condition(name, f"max |stored - fixed| (worst: pulse {worst + 1}, {stored[worst]:.9g} against "
                     f"{fixed[worst]:.9g})", float(distance[worst]), tolerance, unit)
