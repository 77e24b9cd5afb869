"""`fatigue-opt report DIR --pdf study.pdf`: the PDF of a study directory, in the styles of
fatigue_opt.report.pdf: the front (2-D and pairs), J and the metrics against each varied
quantity, the strategy families along the front, the spread over the study, the failures."""
from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np
from reportlab.lib.units import cm
from reportlab.platypus import Image, KeepTogether, PageBreak, Spacer

from fatigue_opt.certify.trust import UNCHECKED
from fatigue_opt.report.pdf import FIGURE_DPI, PAGE_WIDTH, _build, _esc, _num, _p, _table
from fatigue_opt.report.plotting import figure_png
from fatigue_opt.sweep import figures
from fatigue_opt.sweep.directory import StudyDirectory, open_study

FAMILY_SIZE = 12  # strategies drawn along the front
FRONT_ROWS = 25  # rows of the front's table


def _image(draw, height_cm: float) -> Image:
    png = figure_png(draw, PAGE_WIDTH / 72.0, height_cm / 2.54, FIGURE_DPI)
    return Image(io.BytesIO(png), width=PAGE_WIDTH, height=height_cm * cm)


def metric_columns(study: StudyDirectory) -> list[str]:
    """J and the criteria, then the model's usual metrics, as far as the table has them."""
    usual = ["a", "b", "c", "final_e"] if study.description["model"] == "ThreeCompartment" else ["final_F", "final_A"]
    columns = ["J"] + [c for c, _ in study.criteria]
    return [c for c in dict.fromkeys(columns + usual) if c in study.table]


def family(study: StudyDirectory, front) -> tuple[list[dict], list[float], str]:
    """Up to FAMILY_SIZE strategies evenly along the front (ordered by its first criterion)."""
    first = study.criteria[0][0]
    if front.empty:
        return [], [], first
    ordered = front.sort_values(first)
    picks = sorted(set(np.linspace(0, len(ordered) - 1, min(FAMILY_SIZE, len(ordered))).round().astype(int)))
    rows = ordered.iloc[picks]
    return [study.result(int(i)) for i in rows["index"]], list(rows[first].astype(float)), first


def study_flowables(study: StudyDirectory) -> list:
    d, table = study.description, study.table
    front = study.front()
    good = figures.certified(table)
    failed = table[table["status"] == "error"] if "status" in table else table.iloc[:0]
    unchecked = int((table["verdict"] == UNCHECKED).sum()) if "verdict" in table else 0
    uncertified = len(table) - len(good) - len(failed) - unchecked
    flow = [_p(f"Study {_esc(d['name'])}", "title"),
            _p(f"{len(d['points'])} points ({_esc(d['sample'])}) on the problem {_esc(d['base'])} "
               f"({_esc(d['model'])}), from {_esc(d['source'])}. Each point was solved and certified like a single "
               f"solve, and its certificate computed again from its result file for this report (<i>fatigue-opt "
               f"check</i>); only certified points enter the front.")]
    rows = [["", "value"], ["points in the study", len(d["points"])], ["solved and certified", len(good)],
            ["solved, certificate fails", uncertified],
            ["solved, certificate could not be re-checked", unchecked], ["failed (error recorded)", len(failed)],
            ["not run yet", len(d["points"]) - len(table)],
            ["criteria of the front", ", ".join(f"{c} ({s})" for c, s in study.criteria)],
            ["non-dominated points", len(front)],
            ["solver time, sum over points", f"{table['time'].sum():.1f} s" if "time" in table else "–"],
            ["warm starts", "from a neighbouring point's optimum" if d.get("warm_start") and d["model"] == "ThreeCompartment"
             else "off" if not d.get("warm_start") else "none: pulse problems start from their multi-start"]]
    for key in study.keys:
        if key in table and len(table):
            rows.append([f"varied: {key}", f"{_num(table[key].min())} … {_num(table[key].max())}"])
    flow += [Spacer(1, 6), _table(rows, [6 * cm, PAGE_WIDTH - 6 * cm])]
    if len(study.criteria) >= 2 and not good.empty:
        flow += [_p("Pareto front", "h1"),
                 _p("The first two criteria of every certified point; the non-dominated points over all criteria are "
                    "circled and joined in the order of the first criterion."),
                 _image(lambda fig: figures.draw_front(fig, table, front, study.criteria, study.keys[0]), 9.5)]
        columns = list(dict.fromkeys([c for c, _ in study.criteria] + ["J"]))
        flow += [PageBreak(), _p("Pairs of criteria", "h2"),
                 _image(lambda fig: figures.draw_pairs(fig, table, front, columns), 15.0)]
        header = ["point"] + study.keys + [c for c, _ in study.criteria] + ["J"]
        shown = front.sort_values(study.criteria[0][0]).head(FRONT_ROWS)
        body = [[int(r["index"])] + [_num(r[k]) for k in header[1:]] for _, r in shown.iterrows()]
        more = f" (the first {FRONT_ROWS} of {len(front)})" if len(front) > FRONT_ROWS else ""
        flow += [_p(f"Non-dominated points{more}", "h2"), _table([header] + body)]
    flow += [PageBreak(), _p("J and the metrics against each varied quantity", "h1"),
             _image(lambda fig: figures.draw_versus(fig, table, study.keys, metric_columns(study)[:5],
                                                                 d.get("log_keys", ())), 17.0)]
    results, position, first = family(study, front)
    if results:
        what = "B(t)" if d["model"] == "ThreeCompartment" else "the pulse train (dot size: amplitude)"
        flow += [PageBreak(), _p("Strategy families along the front", "h1"),
                 _p(f"{what} of {len(results)} point{'s' if len(results) > 1 else ''} spread along the front, coloured by {_esc(first)}: how the "
                    f"optimal strategy changes from one end of the front to the other."),
                 _image(lambda fig: figures.draw_family(fig, results, position, f"{first}: position on the front"),
                        10.0)]
    flow += [KeepTogether([_p("Spread over the study" + (" (the population)" if d["sample"] == "population" else ""),
                              "h1"),
             _p("Histograms with the median (solid) and the 5th and 95th percentiles (dotted)"
                + (", and the first two varied quantities coloured by J." if len(study.keys) >= 2 else ".")),
             _image(lambda fig: figures.draw_spread(fig, table, metric_columns(study)[:3], study.keys,
                                                                 d.get("log_keys", ())),
                    13.0 if len(study.keys) >= 2 else 6.5)])]
    if len(failed):
        flow += [_p("Failed points", "h1"),
                 _table([["point", "error"]] + [[int(r["index"]), str(r["error"])[:300]] for _, r in failed.iterrows()],
                        [2 * cm, PAGE_WIDTH - 2 * cm])]
    return flow


def write_study_report(directory: str | Path, pdf: str | Path, fmu_dir: Path | None = None,
                       say: Callable[[str], None] = lambda line: None):
    """The report of a study directory, each point's certificate computed again first against
    the FMUs in `fmu_dir` (StudyDirectory.rechecked; `say` gets a line per point)."""
    study = open_study(directory).rechecked(fmu_dir, say)
    _build(Path(pdf), f"Study {study.name}", study_flowables(study))
