"""The PDF report of a stimulation session (DIR/session.json): the task per train, the fatigue
states across the session, the chosen pulse trains, and the baselines side by side."""
from __future__ import annotations

import io
from pathlib import Path

from matplotlib.ticker import MaxNLocator
from reportlab.lib.units import cm
from reportlab.platypus import Image, KeepTogether, Spacer

from fatigue_opt.report.pdf import FIGURE_DPI, PAGE_WIDTH, _build, _esc, _num, _p, _table
from fatigue_opt.report.plotting import BASELINE_STYLE, COLORS, figure_png

OPTIMIZED = "receding horizon"


def _runs(data: dict) -> list[tuple[str, list]]:
    runs = [(OPTIMIZED, data["trains"])]
    return runs + [(name, b["trains"]) for name, b in data["baselines"].items()]


def _image(draw, height_cm: float) -> Image:
    png = figure_png(draw, PAGE_WIDTH / 72.0, height_cm / 2.54, FIGURE_DPI)
    return Image(io.BytesIO(png), width=PAGE_WIDTH, height=height_cm * cm)


def draw_task(fig, data: dict):
    """Least force in the hold window of each train (the task's margin) and A after each rest."""
    target = data["problem"]["force"]
    top, bottom = fig.subplots(2, 1, sharex=True)
    for k, (name, trains) in enumerate(_runs(data)):
        if not trains:
            continue
        index = [t["index"] + 1 for t in trains]
        style = {"color": COLORS[k % len(COLORS)], "linewidth": 1.6 if k == 0 else 1.0}
        top.plot(index, [min(t["checks"]) for t in trains], label=name, **style)
        bottom.plot(index, [t["end_state"]["A"] for t in trains], **style)
    top.axhline(target, **BASELINE_STYLE, label=f"task: F ≥ {target:g} N")
    top.set_ylabel("least F in the\nhold window (N)")
    top.legend(fontsize=6.5, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False)
    bottom.set_ylabel("A after rest (N/s)")
    bottom.set_xlabel("train")
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))  # trains are counted: no tick at 1.5
    fig.tight_layout()


def draw_fatigue(fig, data: dict):
    """A, Km and tau1 after each rest, one line per strategy; the legend in a row of its own
    above the three plots (inside the A plot it hid the lines)."""
    grid = fig.add_gridspec(2, 3, height_ratios=[1, 7])
    axes = [fig.add_subplot(grid[1, j]) for j in range(3)]
    for k, (name, trains) in enumerate(_runs(data)):
        if not trains:
            continue
        t = [r["start_time"] + data["problem"]["period"] for r in trains]
        for ax, state in zip(axes, ("A", "Km", "tau1")):
            ax.plot(t, [r["end_state"][state] for r in trains], color=COLORS[k % len(COLORS)],
                    linewidth=1.6 if k == 0 else 1.0, label=name)
    for ax, (state, unit) in zip(axes, (("A", "N/s"), ("Km", "1"), ("tau1", "s"))):
        ax.set_title(f"{state} ({unit})", fontsize=8)
        ax.set_xlabel("session time (s)", fontsize=7)
        ax.tick_params(labelsize=6.5)
    key = fig.add_subplot(grid[0, :])
    key.axis("off")
    handles, labels = axes[0].get_legend_handles_labels()
    key.legend(handles, labels, fontsize=6.5, loc="center", ncol=len(labels), frameon=False)
    fig.tight_layout()


def draw_raster(fig, data: dict):
    """Pulses given (amplitude > 0) in the chosen trains: train against train-local time,
    amplitude as the colour."""
    ax = fig.subplots(1, 1)
    trains = data["trains"]
    given = [(t, r["index"] + 1, a) for r in trains for t, a in zip(r["times"], r["amplitudes"]) if a > 0]
    x, y, c = zip(*given) if given else ((), (), ())
    points = ax.scatter(x, y, c=c, cmap="viridis", vmin=0, vmax=1, s=10, marker="|" if len(trains) > 30 else "s")
    fig.colorbar(points, ax=ax, label="amplitude η")
    start, end = data["problem"]["window"]
    ax.axvspan(start, end, color="0.9", zorder=0, label="hold window")
    on = data["problem"]["on"]
    ax.set_xlim(-0.02 * on, 1.02 * on)  # the whole train, also where no pulse is given
    ax.set_xlabel("time in the train (s)")
    ax.set_ylabel("train")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.invert_yaxis()
    ax.legend(fontsize=6.5, loc="lower right")
    fig.tight_layout()


def _summaries(data: dict) -> dict[str, dict]:
    """Each strategy's summary over the trains the receding horizon has done (all of them when
    the session is complete; the first ones of an interrupted session)."""
    from fatigue_opt.solvers.session import summary, train_from_dict

    done = len(data["trains"]) or None
    return {name: summary([train_from_dict(t) for t in trains[:done]], None) for name, trains in _runs(data)}


def comparison_rows(data: dict) -> list[list]:
    rows = [["strategy", "trains meeting the task", "first miss", "pulses", "Σ amplitude", "A end (N/s)",
             "Km end", "tau1 end (s)", "A lost (N/s)"]]
    for name, s in _summaries(data).items():
        if not s:
            continue
        f = s["final_state"]
        rows.append([name, f"{s['trains_met']}/{s['trains']}", s["first_miss"] or "none", s["pulses"],
                     _num(s["amplitude_sum"], 5), _num(f["A"], 7), _num(f["Km"], 5), _num(f["tau1"], 5),
                     _num(s["A_loss"], 5)])
    return rows


def saved_rows(data: dict) -> list[list]:
    """Fatigue saved against each baseline, where both reached the same number of trains."""
    summaries = _summaries(data)
    s = summaries.pop(OPTIMIZED)
    rows = [["against", "more trains meeting the task", "A lost less by (N/s)", "share of the baseline's loss"]]
    for name, bs in summaries.items():
        if not s or not bs:
            continue
        saved = bs["A_loss"] - s["A_loss"]
        rows.append([name, s["trains_met"] - bs["trains_met"], _num(saved, 5),
                     f"{100 * saved / bs['A_loss']:.1f} %" if bs["A_loss"] else "–"])
    return rows


def write_session_report(data: dict, path: Path):
    problem = data["problem"]
    title = problem.get("title") or problem["name"]
    k = problem["trains_ahead"]
    flow = [_p(_esc(title), "title"),
            _p(f"Session: {problem['trains']} trains of {problem['on']:g} s with {problem['rest']:g} s rest; "
               f"{len(problem['times'])} pulses per train on a fixed grid, amplitudes chosen per pulse. Task: "
               f"F ≥ {problem['force']:g} N over {problem['window'][0]:g}–{problem['window'][1]:g} s of each train "
               f"(checked just before each pulse in the window and at its end). Objective: the least fatigue, the "
               f"largest A at the end of the look-ahead of {'all remaining' if k == 0 else k} train(s). "
               f"Status: {_esc(data['status'])}, {len(data['trains'])} trains done.", "body"),
            _p("Each window of trains runs in its own frame of DingForceFatigue started from the handed-over state "
               "(a generated wrapper that exposes the states' start values as parameters); inside a window the FMU "
               "state saved before each pulse gives the amplitude derivatives without re-simulating.", "small"),
            Spacer(1, 0.3 * cm), _p("Strategies side by side" + ("" if data["status"] == "complete" else
                                     f" (over the first {len(data['trains'])} trains, those done)"), "h2"),
            _table(comparison_rows(data))]
    saved = saved_rows(data)
    if len(saved) > 1:
        flow += [Spacer(1, 0.2 * cm), _p("Fatigue saved by the receding horizon", "h2"), _table(saved)]
    verdicts = [t["solver"].get("certificate", {}).get("verdict") for t in data["trains"]]
    if any(verdicts):
        flow.append(_p(f"Certificates (KKT conditions of each train's window on the adjoint module's path, from the "
                       f"train's start state), as each train's solve recorded them (those of trains an earlier run "
                       f"solved are read from session.json; <i>fatigue-opt check DIR/session.json</i> computes every "
                       f"one again): {verdicts.count('holds')} hold, {verdicts.count('fails')} fail, "
                       f"{len(verdicts) - verdicts.count('holds') - verdicts.count('fails')} not run.", "body"))
    wall = data.get("wall_time_trains")
    if wall and data["trains"]:
        flow.append(_p(f"Solve time: {wall:.1f} s for {len(data['trains'])} trains, "
                       f"{wall / len(data['trains']):.2f} s per train (all runs of session.json together).", "small"))
    flow += [KeepTogether([_p("Task and fatigue per train", "h2"), _image(lambda fig: draw_task(fig, data), 10.0)]),
             KeepTogether([_p("Fatigue states across the session (after each rest)", "h2"),
                           _image(lambda fig: draw_fatigue(fig, data), 6.0)])]
    if data["trains"]:
        flow.append(KeepTogether([_p("Pulses of the chosen trains", "h2"), _image(
            lambda fig: draw_raster(fig, data), min(18.0, 5.0 + 0.25 * len(data["trains"])))]))
    _build(path, title, flow)
