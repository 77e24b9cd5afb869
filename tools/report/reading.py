"""A plain-language reading of a computed strategy: its phases, as the thesis' chapter 5 does
by hand, generated from the control itself."""
from __future__ import annotations

import numpy as np

LEVELS = [("high", 0.5), ("moderate", 0.1), ("low", 1e-6)]  # fraction of the peak effort
PHRASES = {"high": "push hard", "moderate": "moderate effort", "low": "little effort", "none": "no effort"}


def _t(seconds: float) -> str:
    return f"{seconds:.3g} s"


def effort_phases(edges: np.ndarray, effort: np.ndarray) -> list[dict]:
    """Consecutive intervals grouped by level relative to the peak effort."""
    peak = float(np.max(effort)) if len(effort) else 0.0

    def level(b):
        if peak <= 0 or b <= 1e-9 * max(1.0, peak):
            return "none"
        return next(name for name, fraction in LEVELS if b >= fraction * peak)

    phases = []
    for k, b in enumerate(effort):
        name = level(b)
        if phases and phases[-1]["level"] == name:
            phases[-1]["end"], phases[-1]["last"] = edges[k + 1], b
            phases[-1]["values"].append(b)
        else:
            phases.append({"level": name, "start": edges[k], "end": edges[k + 1], "first": b, "last": b,
                           "values": [b]})
    return phases


def read_effort(data: dict, baseline: dict | None = None) -> list[str]:
    edges = np.array(data["control"]["time"])
    effort = np.array(data["control"]["value"])
    tr = data["trajectory"]
    t, MA, MF = np.array(tr["time"]), np.array(tr["MA"]), np.array(tr["MF"])
    if data["status"] == "unbounded":
        return ["There is no optimal strategy: without a lower bound on B the objective grows without limit "
                "(negative effort drives the fatigued units MF below zero, which is not physical). With B >= 0 the "
                "problem has an optimum."]
    if np.max(np.abs(effort)) <= 1e-9:
        return ["The best strategy is not to exert any effort: with this objective every motor unit activated "
                "costs more in fatigue and effort than it brings, so B = 0 throughout and MA = MF = 0."]
    lines = []
    peak_k = int(np.argmax(effort))
    lines.append(f"The effort peaks at B = {effort[peak_k]:.3g} 1/s between {_t(edges[peak_k])} and "
                 f"{_t(edges[peak_k + 1])}.")
    for phase in effort_phases(edges, effort):
        values = np.array(phase["values"])
        inside = (t >= phase["start"]) & (t <= phase["end"])
        ma_end = float(np.interp(phase["end"], t, MA))
        trend = ""
        if len(values) > 1 and phase["level"] != "none":
            if phase["last"] < 0.8 * phase["first"]:
                trend = f", easing off from {phase['first']:.3g} to {phase['last']:.3g} 1/s"
            elif phase["last"] > 1.25 * phase["first"]:
                trend = f", building up from {phase['first']:.3g} to {phase['last']:.3g} 1/s"
            else:
                trend = f", about {values.mean():.3g} 1/s"
        elif phase["level"] != "none":
            trend = f", {phase['first']:.3g} 1/s"
        what = {"high": "resting motor units are recruited fast",
                "moderate": "recruitment continues at a slower rate",
                "low": "just enough drive to keep the active units",
                "none": "the muscle runs on the units already active"}[phase["level"]]
        ma_range = f"MA {float(MA[inside].min()):.3g}-{float(MA[inside].max()):.3g} %" if inside.any() else ""
        lines.append(f"From {_t(phase['start'])} to {_t(phase['end'])}: {PHRASES[phase['level']]}{trend}; {what} "
                     f"({ma_range}, {ma_end:.3g} % active at {_t(phase['end'])}).")
    lines.append(f"At the end, {MA[-1]:.3g} % of the motor units are active and {MF[-1]:.3g} % fatigued.")
    if baseline is not None:
        m, b = data["metrics"], baseline["metrics"]
        lines.append(f"Against the constant effort of the baseline ({_label(baseline)}), this strategy spends "
                     f"{100 * m['c'] / b['c']:.3g} % of its total effort (c = {m['c']:.4g} against {b['c']:.4g}) for "
                     f"{100 * m['a'] / b['a']:.4g} % of its active motor-unit time (a = {m['a']:.5g} against "
                     f"{b['a']:.5g} %.s) and {100 * m['b'] / b['b']:.4g} % of its fatigue (b).")
    return lines


def _label(data: dict) -> str:
    return data["problem"]["meta"]["name"]


def read_control(data: dict, baseline: dict | None = None) -> list[str]:
    """The reading of a piecewise-constant control on a model other than ThreeCompartment: its
    phases by level, and the weighted outputs at T, in the declaration's names and units."""
    from fatigue_opt.kinds.effort import control_display
    from fatigue_opt.modelica import declaration

    declared = declaration(data["model"])
    control, shown, scale = control_display(data["model"])
    unit = f" {shown}" if shown else ""
    edges, values = np.array(data["control"]["time"]), scale * np.array(data["control"]["value"])
    if np.max(np.abs(values)) <= 1e-9:
        lines = [f"The best strategy is {control} = 0 throughout: with these weights any {control} costs more "
                 f"than it brings."]
    else:
        peak = int(np.argmax(values))
        lines = [f"{control} peaks at {values[peak]:.4g}{unit} between {_t(edges[peak])} and {_t(edges[peak + 1])}."]
        for phase in effort_phases(edges, values):
            v = np.array(phase["values"])
            level = "zero" if phase["level"] == "none" else f"{phase['level']} ({v.min():.4g} to {v.max():.4g}{unit})"
            lines.append(f"From {_t(phase['start'])} to {_t(phase['end'])}: {control} {level}.")
    weights = data["problem"]["objective"]["weights"]
    final = data["final_state"]
    shown_units = {name: declared.shown_unit(name) for name in weights}
    terms = [f"{name}(T) = {final[name]:.6g}{'' if shown_units[name] in ('', '1') else ' ' + shown_units[name]} "
             f"(weight {w:g})" for name, w in weights.items() if w]
    lines.append("At the end: " + "; ".join(terms) + f"; J = {data['objective']:.8g}.")
    if baseline is not None:
        lines.append(f"The baseline ({_label(baseline)}) reaches J = {baseline['objective']:.8g}.")
    return lines


def read_pulses(data: dict, baseline: dict | None = None) -> list[str]:
    problem = data["problem"]
    T, gap = problem["horizon"]["t_final"], problem["pulses"]["min_interval"]
    times = np.array(data["pulses"]["times"])
    amps = np.array(data["pulses"]["amplitudes"])
    gaps = np.diff(np.append(times, T))
    between = gaps[:-1] * 1000
    lines = [f"{len(times)} pulses over {1000 * T:.4g} ms; the first at t = 0, the last at {1000 * times[-1]:.4g} ms "
             f"({1000 * gaps[-1]:.3g} ms before the end of the train)."]
    if len(between) >= 2:
        if between[-1] < 0.7 * between[0]:
            lines.append(f"The pulses crowd toward the end: the interpulse intervals shrink from {between[0]:.3g} ms "
                         f"to {between[-1]:.3g} ms, so that the force peaks at the end of the train (each pulse "
                         "closely following another is enhanced, R_i > 1).")
        elif between[-1] > 1.4 * between[0]:
            lines.append(f"The pulses spread out: the intervals grow from {between[0]:.3g} to {between[-1]:.3g} ms.")
        elif between.max() < 1.3 * between.min():
            lines.append(f"The pulses are nearly evenly spread ({between.min():.3g} to {between.max():.3g} ms apart).")
        else:
            lines.append(f"The pulses are irregularly spread, {between.min():.3g} to {between.max():.3g} ms apart.")
    tight = [i for i, g in enumerate(gaps) if g <= gap + 1e-9]
    if tight:
        lines.append("As close as allowed (" + f"{1000 * gap:.3g} ms): " +
                     ", ".join(f"pulses {i + 1} and {i + 2}" if i + 1 < len(times) else "the last pulse and the end"
                               for i in tight) + ".")
    optimized = "amplitudes" in problem["pulses"]["optimize"] and data["status"] != "evaluated"
    if np.all(amps >= 1 - 1e-9):
        lines.append("Every pulse has the full amplitude: more stimulation always raised the final force here."
                     if optimized else "Every pulse has the full amplitude (fixed, not optimized).")
    else:
        reduced = [f"pulse {i + 1}: {a:.3g}" for i, a in enumerate(amps) if a < 1 - 1e-9]
        lines.append("Reduced amplitudes: " + ", ".join(reduced) + ".")
    lines += _quantity_lines(data)
    F = data["final_state"]
    lines.append(f"At the end of the train F = {F['F']:.5g} N, with the fatigue states A = {F['A']:.5g} N/s, "
                 f"Km = {F['Km']:.4g}, tau1 = {1000 * F['tau1']:.4g} ms.")
    if baseline is not None:
        B = baseline["final_state"]
        lines.append(f"The baseline ({_label(baseline)}) ends at F = {B['F']:.5g} N: "
                     f"{'+' if F['F'] >= B['F'] else ''}{F['F'] - B['F']:.4g} N with this train.")
    lines += _weighted_lines(data, baseline)
    return lines


def _weighted_lines(data: dict, baseline: dict | None) -> list[str]:
    """The outputs other than F that the objective weights (Marion 2013's knee angle), at T in
    their display units, against the baseline's."""
    from fatigue_opt.kinds.pulses import final_values

    weights = data["problem"].get("objective_pulses", {}).get("weights") or {}
    shown = {name: (unit, scale) for name, unit, scale in final_values(data["model"])}
    terms = []
    for name, w in weights.items():
        if not w or name == "F" or name not in shown:
            continue
        unit, scale = shown[name]
        unit = "" if unit in ("", "1") else f" {unit}"
        term = f"{name}(T) = {scale * data['final_state'][name]:.5g}{unit} (weight {w:g}"
        if baseline is not None:
            term += f"; the baseline {scale * baseline['final_state'][name]:.5g}{unit}"
        terms.append(term + ")")
    return ["The objective weighs " + "; ".join(terms) + "."] if terms else []


def _quantity_lines(data: dict) -> list[str]:
    """One line per pulse quantity beyond the amplitudes (widths, intensities): where it lies
    within its bounds, and whether the optimizer moved it."""
    from fatigue_opt.kinds.pulses import quantity_display
    from fatigue_opt.modelica import declaration
    from fatigue_opt.problems import problem_from_dict

    problem = problem_from_dict(data["problem"], "result")
    lines = []
    for name, quantity in declaration(problem.model).pulse.quantities.items():
        if name == "amplitudes" or name not in data["pulses"]:
            continue
        values = np.array(data["pulses"][name])
        low, high = problem.quantity_bounds(quantity)
        shown, scale = quantity_display(quantity.unit)
        unit = f" {shown}" if shown else ""
        state = "optimized" if name in problem.optimize and data["status"] != "evaluated" else "fixed"
        at_high, at_low = np.all(values >= high - 1e-9 * (high - low)), np.all(values <= low + 1e-9 * (high - low))
        values, low, high = scale * values, scale * low, scale * high
        if at_high:
            lines.append(f"All {name} sit at their upper bound, {high:.4g}{unit} ({state}).")
        elif at_low:
            lines.append(f"All {name} sit at their lower bound, {low:.4g}{unit} ({state}).")
        else:
            lines.append(f"The {name} ({state}) range from {values.min():.4g} to {values.max():.4g}{unit}, "
                         f"within [{low:.4g}, {high:.4g}]{unit}.")
    return lines


def read_strategy(data: dict, baseline: dict | None = None) -> list[str]:
    from fatigue_opt.kinds import kind_of

    return kind_of(data["model"]).read(data, baseline)
