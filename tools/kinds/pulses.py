"""The pulse kind: a train of pulse times and the per-pulse quantities the model declares
(amplitudes, widths, intensities), the objective a weighted sum of declared outputs at T."""
from __future__ import annotations

import math

import numpy as np

NAME = "pulses"
FORM = "pulses"
PLOTTED = ("F", "A", "tau1")  # the columns report.plotting.draw_pulses draws
# (unit, displayUnit) -> factor: times are shown in ms, angles in degrees
DISPLAY_SCALES = {("s", "ms"): 1000.0, ("rad", "deg"): 180 / math.pi, ("rad/s", "deg/s"): 180 / math.pi}
QUANTITY_DISPLAY = {"s": ("µs", 1e6)}  # per-pulse quantities in s (widths) are shown in microseconds


def quantity_display(unit: str | None) -> tuple[str, float]:
    """(unit shown, scale) of a per-pulse quantity declared in `unit`: widths in µs, the others
    in their own unit ("" for a dimensionless one)."""
    return QUANTITY_DISPLAY.get(unit or "", ("" if unit in (None, "", "1") else unit, 1.0))


def parse(root, horizon, common: dict):
    from fatigue_opt.problems import pulse_tables

    return pulse_tables(root, horizon, common)


def to_dict(problem) -> dict:
    pulses = {"count": problem.count, "min_interval": problem.min_interval, "optimize": list(problem.optimize)}
    if problem.times is not None:
        pulses["times"] = list(problem.times)
    if problem.amplitudes is not None:
        pulses["amplitudes"] = list(problem.amplitudes)
    for name, values in problem.quantities.items():
        pulses[name] = list(values)
    if problem.bounds:
        pulses["bounds"] = {name: list(pair) for name, pair in problem.bounds.items()}
    objective = ({"maximize": "F_final"} if problem.weights == {"F": 1.0}
                 else {"maximize": "weighted", "weights": dict(problem.weights)})
    if problem.tracking is not None:
        t = problem.tracking
        objective["tracking"] = {"output": t.output, "weight": t.weight, "target_times": list(t.times),
                                 "target_values": list(t.values)}
    if problem.charge:
        objective["charge"] = {"weight": problem.charge}
    if problem.counts:
        objective["pulse_count"] = {"cost": problem.pulse_cost, "counts": list(problem.counts)}
    return {"pulses": pulses, "objective_pulses": objective}


def solve(problem, fmu_path, monitor=None, strategy=None):
    from fatigue_opt.solvers.pulses import solve_pulses

    return solve_pulses(problem, fmu_path, monitor, train=strategy)


def check_result(data: dict, problem, source: str):
    from fatigue_opt.modelica import declaration
    from fatigue_opt.results import ResultError, finite

    names = ("times", *declaration(problem.model).pulse.quantities)
    pulses = data.get("pulses")
    if not isinstance(pulses, dict) or not all(isinstance(pulses.get(k), list) for k in names):
        raise ResultError(f"{source}: a pulse result needs " + " and ".join(f"pulses.{k}" for k in names))
    # a per-pulse array the model does not declare would be checked by no condition, yet read as
    # part of the train (e.g. intensities on Ding2007): a claim the certificate cannot stand for
    unknown = sorted(set(pulses) - {*names, "unit_times"})
    if unknown:
        raise ResultError(f"{source}: pulses.{unknown[0][:60]} is not a pulse quantity of {problem.model} "
                          f"(expected {', '.join(names)})")
    for k in names:
        if len(pulses[k]) != problem.count:
            raise ResultError(f"{source}: {len(pulses[k])} pulse {k} for count = {problem.count}")
    for k, v in enumerate(v for name in names for v in pulses[name]):
        finite(v, f"{source}: pulses value {k}")


def feasibility(sm, problem, data: dict, source: str):
    from fatigue_opt.certify.feasibility import check_domain, pulse_constraints
    from fatigue_opt.certify.pulses import pulse_parameters, stored_quantities, train_values
    from fatigue_opt.modelica import declaration

    times = np.asarray(data["pulses"]["times"], float)
    quantities = stored_quantities(problem, data["pulses"])
    values = train_values(problem, times, quantities)
    values.pop(declaration(problem.model).pulse.count)
    check_domain(sm, values, source, pulse_parameters(sm, problem, times, quantities))
    return pulse_constraints(problem, times, quantities), (times, quantities)


def optimality(sm, problem, data: dict, train, fmu_path, source: str):
    from fatigue_opt.certify.pulses import pulse_conditions
    from fatigue_opt.certify.replay import replay_pulses

    times, quantities = train
    conditions = replay_pulses(sm, problem, data, times, quantities, source)
    optimality_conditions, details = pulse_conditions(sm, problem, times, quantities, fmu_path)
    if problem.counts:
        conditions += count_conditions(sm, problem, data, fmu_path, source)
    return conditions + optimality_conditions, details


def count_conditions(sm, problem, data: dict, fmu_path, source: str) -> list[dict]:
    """A pulse-count cost: every count of problem.counts solved once (solver.counts), each row's
    train checked as the chosen train is (feasible, its J replayed, the necessary conditions),
    and the result's count the best of them. What no certificate can check is that each count's
    train is the best at its count rather than a worse stationary one: that is its multi-start's."""
    import dataclasses

    from fatigue_opt.certify.conditions import CertificateError, condition
    from fatigue_opt.certify.provenance import FINISHED, UNFINISHED
    from fatigue_opt.certify.pulses import pulse_conditions
    from fatigue_opt.certify.replay import agreement_tolerance
    from fatigue_opt.results import ResultError

    name = "pulse count the best of the counts solved"
    rows = data["solver"].get("counts")
    low, high = problem.counts
    if rows is None and data["status"] == "evaluated":  # a given train at the problem's count: no choice made
        return [condition(name, f"not run: the train of {problem.count} pulses was given, not chosen among counts",
                          0.0, 0.0, info=True)]
    complete = isinstance(rows, list) and all(isinstance(r, dict) for r in rows) and \
        sorted(r.get("count") for r in rows if isinstance(r.get("count"), int)) == list(range(low, high + 1))
    if not complete and data["status"] == "cancelled":  # stopped before every count was solved
        return [condition(name, f"the solve was cancelled before every count of {low}..{high} was solved", 1.0, 0.0,
                          "relative")]
    if not complete:
        raise CertificateError(f"{source}: solver.counts: expected one row per count {low}..{high} of "
                               "[objective_pulses.pulse_count]")
    values = {r["count"]: r.get("objective") for r in rows}
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values.values()):
        raise CertificateError(f"{source}: solver.counts: expected a finite objective per count")
    unsolved, failing, replayed = [], [], {problem.count: data["objective"]}
    for row in rows:
        m = row["count"]
        at_m, where = dataclasses.replace(problem, count=m), f"{source}: solver.counts, count {m}"
        if row.get("status") not in FINISHED + UNFINISHED:
            raise CertificateError(f"{where}: status is {str(row.get('status'))[:40]!r}, expected one of "
                                   f"{', '.join(FINISHED + UNFINISHED)}")
        if row.get("pulse_cost") != at_m.count_cost():
            failing.append(f"{m}: pulse_cost {str(row.get('pulse_cost'))[:20]}, expected {at_m.count_cost():g}")
        if row["status"] == "failed":
            unsolved.append(m)
            continue
        try:
            check_result(row, at_m, where)
        except ResultError as exc:
            raise CertificateError(f"{exc} (each row holds its count's train, as the solver writes it)") from None
        if m == problem.count:  # the chosen train, checked as the result's
            if not all(np.array_equal(np.asarray(row["pulses"][k], float), np.asarray(data["pulses"][k], float))
                       for k in row["pulses"] if k != "unit_times"):
                failing.append(f"{m}: the row's train is not the result's")
        else:
            checks, train = feasibility(sm, at_m, row, where)
            optimality_checks, details = pulse_conditions(sm, at_m, *train, fmu_path)
            failing += [f"{m}: {c['name']}" for c in checks + optimality_checks if c["verdict"] == "fails"]
            replayed[m] = details["objective"]
    J = data["objective"]
    scale = max(1.0, abs(J))
    residual = max(max(abs(values[m] - v) for m, v in replayed.items()), max(replayed.values()) - J, 0.0) / scale
    return [
        condition(name, f"n = {problem.count} of {low}..{high}: max(|J(m) in solver.counts - J(m) of its train "
                  "recomputed|, max_m J(m) - J) / max(1, |J|) (cost included; counts whose every start failed left "
                  "out)", residual, agreement_tolerance(problem), "relative"),
        condition("every count solved", f"counts of {low}..{high} whose every start failed"
                  + (f": {', '.join(map(str, unsolved))}" if unsolved else ": none"), len(unsolved), 0.0, "counts"),
        condition("the other counts' trains feasible and stationary", "conditions the train of another count fails "
                  "(the constraints and the necessary conditions, as for the chosen train), and rows whose price per "
                  "pulse or train is not theirs"
                  + (f": {'; '.join(failing)}" if failing else ": none"), len(failing), 0.0, "conditions"),
    ]


def published(problem, J: float, verdict: str, status: str, train):
    from fatigue_opt.certify.pulses import published_pulses

    return published_pulses(problem, J, verdict, status, train)


def draw(fig, runs, baseline=None):
    from fatigue_opt.report.plotting import draw_pulses

    draw_pulses(fig, runs, baseline)


def read(data: dict, baseline=None) -> list[str]:
    from fatigue_opt.report.reading import read_pulses

    return read_pulses(data, baseline)


def problem_rows(data: dict) -> list[list[str]]:
    from fatigue_opt.modelica import declaration
    from fatigue_opt.problems import problem_from_dict

    problem = data["problem"]
    pulses = problem["pulses"]
    table = problem["objective_pulses"]
    weights = table.get("weights", {"F": 1.0})
    objective = " + ".join(f"{'' if w == 1 else f'{w:g}·'}{s}(T)" for s, w in weights.items())
    if "tracking" in table:
        t = table["tracking"]
        times, values = t["target_times"], t["target_values"]
        unit = declaration(problem["model"]["name"]).unit(t["output"])
        unit = "" if unit in ("", "1") else f" {unit}"  # the target in the output's unit (N for F)
        target = (f"{values[0]:g}{unit}" if len(set(values)) == 1 else
                  "the line through " + ", ".join(f"({a:g} s, {v:g}{unit})" for a, v in zip(times, values)))
        objective += (f" − {t['weight']:g}·∫ ({t['output']}(t) − {target})² dt over "
                      f"[{times[0]:g}, {times[-1]:g}] s")
    controls = ", ".join(pulses["optimize"]) or "none (the train is simulated)"
    p = problem_from_dict(problem, "result")
    if p.charge:
        unit, scale = quantity_display(p.charge_unit())  # a charge in s (amplitude times width) in µs
        objective += (f" − {p.charge / scale:g}·Σ_i {'·'.join(declaration(p.model).pulse.quantities)} "
                      f"({unit or '1'})")
    counted = []
    if p.counts:
        objective += f" − {p.pulse_cost:g}·n"
        table = data.get("solver", {}).get("counts") or []
        solved = ", ".join(f"{r['count']}: {r['objective']:.6g}" for r in table if isinstance(r, dict) and
                           isinstance(r.get("objective"), (int, float)))
        counted = [["pulse count", f"n = {p.count}, the best of n = {p.counts[0]}..{p.counts[1]} solved one by one"
                                   + (f" (J per n: {solved})" if solved else "")]]
    boxes = ", ".join(f"{name} in [{scale * low:g}, {scale * high:g}]{' ' + unit if unit else ''}"
                      for name, q in declaration(p.model).pulse.quantities.items()
                      for low, high in [p.quantity_bounds(q)] for unit, scale in [quantity_display(q.unit)])
    return [["objective", f"maximize {objective}"], ["horizon", f"T = {problem['horizon']['t_final']:g} s"],
            ["pulses", f"n = {pulses['count']}, t_1 = 0, t_(i+1) − t_i ≥ I_m = {1000 * pulses['min_interval']:g} ms "
                       f"(also before T), {boxes}"],
            ["controls", controls], *counted]


def final_values(model: str) -> list[tuple[str, str, float]]:
    """(name, unit shown, scale) of the final values a pulse result's table shows: the
    model's declared objectives, in their display units."""
    from fatigue_opt.modelica import declaration

    declared = declaration(model)
    rows = []
    for name in declared.objectives:
        variable = declared.variables[name]
        scale = DISPLAY_SCALES.get((variable.unit, variable.display_unit), 1.0)
        rows.append((name, variable.display_unit if scale != 1.0 else variable.unit, scale))
    return rows


def table_rows(data: dict, baseline: dict | None = None) -> list[tuple]:
    return [(f"{name}(T)", scale * data["final_state"][name],
             scale * baseline["final_state"][name] if baseline else None, unit)
            for name, unit, scale in final_values(data["model"])]


def displayable(data: dict, source: str):
    from fatigue_opt.modelica import declaration
    from fatigue_opt.results import ResultError, is_finite

    bad = [k for k in declaration(data["model"]).objectives if not is_finite(data["final_state"].get(k))]
    if bad:
        raise ResultError(f"{source}: final_state {', '.join(bad)}: expected finite numbers")


def compare_columns(data: dict) -> list[tuple[str, float]]:
    """(header, value) of the columns a run adds to the window's comparison table."""
    return [(f"F(T) {data.get('units', {}).get('F', 'N')}", data["final_state"]["F"]),
            (f"A(T) {data.get('units', {}).get('A', 'N/s')}", data["final_state"]["A"])]
