"""The effort kind: one continuous control of the model (ThreeCompartment's brain effort B,
XiaFreyLaw's target load TL, VeltinkRiener's current I) held piecewise constant on N intervals;
the objective weights the declared running integrals at T (solvers.effort)."""
from __future__ import annotations

import numpy as np

NAME = "effort"
FORM = "effort"
METRIC_NAMES = {"a": ("a = ∫MA dt", "%·s"), "b": ("b = ∫MF dt", "%·s"), "c": ("c = ∫B dt", "1"),
                "a_over_b": ("a/b", "1"), "a_over_c": ("a/c", "%·s"), "a_over_bc": ("a/(b·c)", "1")}
PLOTTED = ("MA", "MF", "Muc")  # the columns report.plotting.draw_effort draws
CONTROL_DISPLAY = {("A", "mA"): 1000.0}  # (unit, displayUnit) -> factor: a current is shown in mA


def control_display(model: str) -> tuple[str, str, float]:
    """(name, unit shown, scale) of the model's control: in its displayUnit where the report
    knows the factor (a current in mA), else in its unit ("" for a dimensionless one)."""
    from fatigue_opt.modelica import declaration

    declared = declaration(model)
    name = declared.controls[0]
    variable = declared.variables[name]
    scale = CONTROL_DISPLAY.get((variable.unit, variable.display_unit))
    if scale is not None:
        return name, variable.display_unit, scale
    shown = declared.shown_unit(name)
    return name, "" if shown in ("", "1") else shown, 1.0


def parse(root, horizon, common: dict):
    from fatigue_opt.problems import effort_tables

    return effort_tables(root, horizon, common)


def to_dict(problem) -> dict:
    control = {"intervals": problem.intervals}
    for key in ("lower", "upper", "fixed"):
        if getattr(problem, key) is not None:
            control[key] = getattr(problem, key)
    control["initial"] = problem.initial
    return {"control": control,
            "objective": {"weights": dict(problem.weights), "exponents": dict(problem.exponents)}}


def solve(problem, fmu_path, monitor=None, strategy=None, start=None):
    from fatigue_opt.solvers.effort import solve_effort

    return solve_effort(problem, fmu_path, monitor, control=strategy, start=start)


def check_result(data: dict, problem, source: str):
    from fatigue_opt.results import ResultError, finite

    control = data.get("control")
    if not isinstance(control, dict) or not all(isinstance(control.get(k), list) for k in ("time", "value")):
        raise ResultError(f"{source}: an effort result needs control.time and control.value")
    if len(control["value"]) != problem.intervals or len(control["time"]) != problem.intervals + 1:
        raise ResultError(f"{source}: control has {len(control['value'])} values on {len(control['time'])} "
                          f"edges, the problem has {problem.intervals} intervals")
    for k, v in enumerate(control["value"]):
        finite(v, f"{source}: control value[{k}]")
    edges = problem.interval_edges()
    for k, v in enumerate(control["time"]):
        finite(v, f"{source}: control time[{k}]")
        if abs(v - edges[k]) > 1e-9 * max(1.0, problem.t_final):
            raise ResultError(f"{source}: control time[{k}] = {v!r}, the problem's interval edge is {edges[k]!r}")


def feasibility(sm, problem, data: dict, source: str):
    from fatigue_opt.certify.feasibility import check_domain, effort_constraints

    u = np.asarray(data["control"]["value"], float)
    check_domain(sm, {name: u for name in sm.inputs}, source)
    return effort_constraints(problem, u), u


def optimality(sm, problem, data: dict, u, fmu_path, source: str):
    from fatigue_opt.certify.effort import effort_conditions, unbounded_conditions
    from fatigue_opt.certify.replay import replay_effort

    conditions = replay_effort(sm, problem, data, u, source)
    if data["status"] == "unbounded":
        conditions += unbounded_conditions(sm, problem, data)
        return conditions, {"method": "no optimum exists: the evidence is recomputed on the symbolic path"}
    optimality_conditions, details = effort_conditions(sm, problem, u)
    return conditions + optimality_conditions, details


def published(problem, J: float, verdict: str, status: str, strategy):
    from fatigue_opt.certify.effort import published_effort

    return published_effort(problem, J, verdict)


def thesis(data: dict) -> bool:
    """A result in the thesis' form (ThreeCompartment: MA, MF, Muc and the metrics a, b, c);
    on another model the report follows the model's declaration."""
    from fatigue_opt.problems import SCHEMA_PARAMETERS

    return data["model"] in SCHEMA_PARAMETERS


def draw(fig, runs, baseline=None):
    from fatigue_opt.report.plotting import draw_control, draw_effort

    (draw_effort if thesis(runs[0][1]) else draw_control)(fig, runs, baseline)


def read(data: dict, baseline=None) -> list[str]:
    from fatigue_opt.report.reading import read_control, read_effort

    return (read_effort if thesis(data) else read_control)(data, baseline)


def problem_rows(data: dict) -> list[list[str]]:
    from fatigue_opt.problems import problem_from_dict
    from fatigue_opt.solvers.effort import objective_formula

    from fatigue_opt.modelica import declaration

    p = problem_from_dict(data["problem"], "result")
    declared = declaration(p.model)
    u, shown, scale = control_display(p.model)
    unit = f" {shown}" if shown else ""
    what = declared.description(u).split(":")[0].split(" (")[0]
    formula = objective_formula(p).replace("int_0^", "∫ from 0 to ").replace("^2", "²")
    bounds = (f"{u} ≥ {scale * p.lower:g}{unit}" if p.lower is not None else f"no lower bound on {u}") + \
             (f", {u} ≤ {scale * p.upper:g}{unit}" if p.upper is not None else "")
    rows = [["objective", formula], ["horizon", f"T = {p.t_final:g} s"], ["control", f"{what[:1].lower()}{what[1:]} "
            f"{u}(t), piecewise constant on N = {p.intervals} intervals of {p.t_final / p.intervals:g} s"],
            ["bounds", bounds]]
    if p.fixed is not None:
        rows.append(["strategy", f"fixed: {u} = {scale * p.fixed:g}{unit} (simulated, not optimized)"])
    return rows


def table_rows(data: dict, baseline: dict | None = None) -> list[tuple]:
    from fatigue_opt.modelica import declaration
    from fatigue_opt.studies.published import METRIC_KEYS

    if not thesis(data):  # the declared objectives that are states, at T
        declared = declaration(data["model"])
        return [(f"{name}(T)", data["final_state"][name], baseline["final_state"][name] if baseline else None,
                 declared.shown_unit(name)) for name in declared.objectives if name in declared.states]
    rows = []
    for key in METRIC_KEYS:
        label, unit = METRIC_NAMES[key]
        rows.append((label, data["metrics"][key], baseline["metrics"][key] if baseline else None, unit))
    return rows


def displayable(data: dict, source: str):
    from fatigue_opt.modelica import declaration
    from fatigue_opt.results import ResultError, is_finite
    from fatigue_opt.studies.published import METRIC_KEYS

    if not thesis(data):
        declared = declaration(data["model"])
        bad = [k for k in declared.objectives if k in declared.states and not is_finite(data["final_state"].get(k))]
        if bad:
            raise ResultError(f"{source}: final_state {', '.join(bad)}: expected finite numbers")
        return
    metrics = data.get("metrics")
    if not isinstance(metrics, dict):
        raise ResultError(f"{source}: metrics is missing; expected {', '.join(METRIC_KEYS)}")
    bad = [k for k in METRIC_KEYS if not is_finite(metrics.get(k))]
    if bad:
        raise ResultError(f"{source}: metrics {', '.join(bad)}: expected finite numbers")


def compare_columns(data: dict) -> list[tuple[str, float]]:
    """(header, value) of the columns a run adds to the window's comparison table."""
    if not thesis(data):  # the weighted outputs at T
        from fatigue_opt.modelica import declaration

        declared = declaration(data["model"])
        return [(f"{name}(T) {declared.shown_unit(name)}".rstrip(), data["final_state"][name])
                for name, w in data["problem"]["objective"]["weights"].items() if w]
    return [(header, data["metrics"][key]) for header, key in
            (("a", "a"), ("b", "b"), ("c", "c"), ("a/(b·c)", "a_over_bc"))]
