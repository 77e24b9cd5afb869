"""Figures of strategies and states, shared by the PDF report and the desktop tool.

Every function draws into a matplotlib Figure it is given (no pyplot, no global state), from
result data (the dict of a result file): the GUI puts the Figure in a Qt canvas, the report
renders it to a 300 dpi image.
"""
from __future__ import annotations

import io
import textwrap

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf"]
BASELINE_STYLE = {"color": "0.45", "linestyle": "--", "linewidth": 1.2}


def _label(data: dict) -> str:
    return data["problem"]["meta"]["name"]


def _runs(data: dict, others: tuple) -> list[tuple[str, dict]]:
    return [(_label(data), data)] + [(_label(d), d) for d in others]


def draw_strategy(fig: Figure, data: dict, baseline: dict | None = None, others: tuple = ()):
    """The strategy and the states of `data` (and of `others`, overlaid), with the baseline."""
    from fatigue_opt.kinds import kind_of

    kind_of(data["model"]).draw(fig, _runs(data, others), baseline)


def draw_effort(fig: Figure, runs: list[tuple[str, dict]], baseline: dict | None = None):
    fig.clear()
    ax_b, ax_x = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 1.3]})
    for k, (label, data) in enumerate(runs):
        color = COLORS[k % len(COLORS)]
        edges, values = np.array(data["control"]["time"]), np.array(data["control"]["value"])
        ax_b.step(edges, np.append(values, values[-1]), where="post", color=color, linewidth=1.5, label=label)
        tr = data["trajectory"]
        t = np.array(tr["time"])
        for name, style in (("MA", "-"), ("MF", ":"), ("Muc", "-.")):
            ax_x.plot(t, tr[name], style, color=color, linewidth=1.4,
                      label=f"{name} ({label})" if len(runs) > 1 else name)
    if baseline is not None:
        b_edges, b_values = np.array(baseline["control"]["time"]), np.array(baseline["control"]["value"])
        ax_b.step(b_edges, np.append(b_values, b_values[-1]), where="post", label="baseline: " + _label(baseline),
                  **BASELINE_STYLE)
        tr = baseline["trajectory"]
        for name in ("MA", "MF"):
            ax_x.plot(tr["time"], tr[name], label=f"{name} baseline", **BASELINE_STYLE)
    ax_b.set_ylabel("brain effort B (1/s)")
    ax_b.set_yscale("symlog", linthresh=0.1)
    ax_b.legend(loc="upper right", fontsize=8)
    ax_b.grid(True, alpha=0.3)
    ax_x.set_xlabel("time t (s)")
    ax_x.set_ylabel("motor units (% of pool)")
    ax_x.legend(loc="best", fontsize=8, ncol=2)
    ax_x.grid(True, alpha=0.3)
    ax_b.set_title("Effort strategy B(t) and motor units: active MA, fatigued MF, resting Muc", fontsize=10)
    fig.tight_layout()


def control_panels(model: str) -> tuple[str, list[tuple[str, list[str]]]]:
    """The control a model declares, and its declared objectives grouped by unit (one panel
    each, in declaration order): what draw_control shows, from the declaration alone."""
    from fatigue_opt.modelica import declaration

    declared = declaration(model)
    groups: dict[str, list[str]] = {}
    for name in declared.objectives:
        groups.setdefault(declared.shown_unit(name) or "1", []).append(name)
    return declared.controls[0], list(groups.items())


def draw_control(fig: Figure, runs: list[tuple[str, dict]], baseline: dict | None = None):
    """The piecewise-constant control and the declared objectives of an effort model other than
    ThreeCompartment (XiaFreyLaw's target load, VeltinkRiener's current), one panel per unit."""
    from fatigue_opt.kinds.effort import control_display
    from fatigue_opt.modelica import declaration

    fig.clear()
    model = runs[0][1]["model"]
    control, groups = control_panels(model)
    _, shown, scale = control_display(model)
    declared = declaration(model)
    axes = fig.subplots(1 + len(groups), 1, sharex=True, squeeze=False)[:, 0]
    entries = list(runs) + ([("baseline: " + _label(baseline), baseline)] if baseline is not None else [])
    for k, (label, data) in enumerate(entries):
        style = dict(BASELINE_STYLE) if baseline is not None and data is baseline else \
            {"color": COLORS[k % len(COLORS)], "linewidth": 1.5}
        edges, values = np.array(data["control"]["time"]), scale * np.array(data["control"]["value"])
        axes[0].step(edges, np.append(values, values[-1]), where="post", label=label, **style)
        tr = data["trajectory"]
        for ax, (_, names) in zip(axes[1:], groups):
            for j, name in enumerate(names):
                if name in tr:
                    # line styles tell the outputs apart, colours the runs (named in the top legend)
                    ax.plot(tr["time"], tr[name], label=name if k == 0 else None,
                            **{**style, "linestyle": ("-", ":", "-.", "--")[j % 4]})
    what = declared.description(control).split(":")[0].split(" (")[0]
    axes[0].set_ylabel(f"{control} ({shown or '1'})")
    axes[0].set_title(textwrap.fill(f"Control {control}(t): {what}; the declared outputs below", 80), fontsize=10)
    axes[0].legend(loc="upper right", fontsize=8)
    for ax, (unit, names) in zip(axes[1:], groups):
        ax.set_ylabel(f"{', '.join(names)} ({unit})", fontsize=8)
        ax.legend(loc="best", fontsize=7, ncol=min(4, len(names)))
    axes[-1].set_xlabel("time t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()


def draw_pulses(fig: Figure, runs: list[tuple[str, dict]], baseline: dict | None = None):
    fig.clear()
    entries = list(runs) + ([("baseline: " + _label(baseline), baseline)] if baseline is not None else [])
    quantities = _other_quantities(entries)
    lines = sum(_wrapped(label).count("\n") + 1 for label, _ in entries)  # of the raster's row labels
    ratios = [max(0.35 + 0.25 * len(entries), 0.1 + 0.4 * lines)] + [0.8] * len(quantities) + [1.4, 1.0]
    grid = fig.add_gridspec(len(ratios), 2, height_ratios=ratios)
    ax_p = fig.add_subplot(grid[0, :])
    ax_q = [fig.add_subplot(grid[1 + j, :], sharex=ax_p) for j in range(len(quantities))]
    ax_f = fig.add_subplot(grid[1 + len(quantities), :], sharex=ax_p)
    ax_a = fig.add_subplot(grid[2 + len(quantities), 0], sharex=ax_p)
    ax_k = fig.add_subplot(grid[2 + len(quantities), 1], sharex=ax_p)
    rows = []
    for k, (label, data) in enumerate(entries):
        is_base = baseline is not None and data is baseline
        style = dict(BASELINE_STYLE) if is_base else {"color": COLORS[k % len(COLORS)], "linewidth": 1.5}
        times = 1000 * np.array(data["pulses"]["times"])
        amps = np.array(data["pulses"]["amplitudes"])
        row = len(entries) - 1 - k  # one raster row per train, the first on top
        ax_p.vlines(times, row, row + 0.8 * amps, colors=style["color"], linewidth=2.5)
        rows.append((row + 0.4, label))
        for ax, (name, unit, scale) in zip(ax_q, quantities):
            if name in data["pulses"]:
                ax.plot(times, scale * np.array(data["pulses"][name]), "o", color=style["color"], markersize=4)
        tr = data["trajectory"]
        t = 1000 * np.array(tr["time"])
        ax_f.plot(t, tr["F"], label=label, **style)
        ax_a.plot(t, tr["A"], **style)
        ax_k.plot(t, 1000 * np.array(tr["tau1"]), **style)
    tracking = runs[0][1]["problem"].get("objective_pulses", {}).get("tracking")
    if tracking and tracking["output"] == "F":  # the target the force tracks, over its window
        ax_f.plot(1000 * np.array(tracking["target_times"]), tracking["target_values"], color="k", linestyle=":",
                  linewidth=1.5, label="target of the tracking")
    ax_p.set_yticks([r for r, _ in rows], [_wrapped(l) for _, l in rows], fontsize=6.5, linespacing=1.0)
    ax_p.set_ylabel("amplitude (1)", fontsize=8)
    ax_p.set_ylim(-0.2, len(entries))
    ax_p.set_title("Pulse trains (bar height = amplitude), force and fatigue states", fontsize=10)
    ax_f.set_ylabel("force F (N)")
    ax_f.set_xlabel("time t (ms)")
    ax_f.legend(loc="upper left", fontsize=8)
    ax_a.set_ylabel("A (N/s)")
    ax_k.set_ylabel("tau1 (ms)")
    for ax in (ax_a, ax_k):
        ax.set_xlabel("time t (ms)")
        ax.xaxis.set_major_locator(MaxNLocator(5))
    for ax, (name, unit, scale) in zip(ax_q, quantities):
        ax.set_ylabel(f"{name} ({unit})", fontsize=8)
        ax.tick_params(labelbottom=False)
    for ax in (ax_p, *ax_q, ax_f, ax_a, ax_k):
        ax.grid(True, alpha=0.3)
    ax_p.tick_params(labelbottom=False)
    fig.tight_layout()


def _other_quantities(entries) -> list[tuple[str, str, float]]:
    """(name, unit shown, scale) of the per-pulse quantities beyond the amplitudes that the
    trains' models declare (widths, intensities): each gets its own row of markers."""
    from fatigue_opt.kinds.pulses import quantity_display
    from fatigue_opt.modelica import declaration

    seen = {}
    for _, data in entries:
        for name, quantity in declaration(data["model"]).pulse.quantities.items():
            if name != "amplitudes" and name not in seen:
                unit, scale = quantity_display(quantity.unit)
                unit = unit or "1"
                seen[name] = (name, unit, scale)
    return list(seen.values())


def _wrapped(label: str, width: int = 30) -> str:
    """A train's name on at most three lines of `width` characters (the raster's row labels)."""
    return textwrap.fill(label, width, max_lines=3, placeholder="…")


def draw_history(fig: Figure, history: list[float], label: str = "objective J"):
    fig.clear()
    ax = fig.subplots()
    if history:
        ax.plot(range(1, len(history) + 1), history, "o-", markersize=3)
    ax.set_xlabel("iteration")
    ax.set_ylabel(label)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()


def figure_png(draw, width_in: float, height_in: float, dpi: int = 300) -> bytes:
    """Render `draw(fig)` to PNG bytes at `dpi` (300: legible in print)."""
    fig = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(fig)
    draw(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
