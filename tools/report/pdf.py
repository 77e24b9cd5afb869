"""PDF strategy reports (reportlab), for a colleague, a coach or a clinician.

A report is built from result files only; it is written to a temporary file and renamed, so a
failed run leaves no report and keeps an earlier one intact.
"""
from __future__ import annotations

import glob
import html
import io
import os
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path

from matplotlib import get_data_path
from reportlab.lib import colors
from reportlab.lib.enums import TA_LEFT
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet
from reportlab.lib.units import cm
from reportlab.pdfbase import pdfmetrics
from reportlab.pdfbase.ttfonts import TTFont
from reportlab.platypus import Image, PageBreak, Paragraph, SimpleDocTemplate, Spacer, Table, TableStyle

from fatigue_opt.certify.trust import UNCHECKED, checked
from fatigue_opt.modelica import declaration, flat_model
from fatigue_opt.report.plotting import draw_strategy, figure_png
from fatigue_opt.studies.published import BAKIR_BEST, BAKIR_SOURCE, METRIC_KEYS, THESIS_SOURCE, THESIS_TABLE, thesis_metrics
from fatigue_opt.report.reading import read_strategy

FONT, BOLD = "DejaVuSans", "DejaVuSans-Bold"
FIGURE_DPI = 300
PAGE_WIDTH = A4[0] - 4 * cm
MODEL_SOURCES = {
    "ThreeCompartment": ("Liu-Brown-Yue three-compartment motor-unit model",
                         "J. Z. Liu, R. W. Brown, G. H. Yue, A dynamical model of muscle activation, fatigue, and "
                         "recovery, Biophys. J. 82 (2002) 2344-2359", THESIS_SOURCE),
    "DingForceFatigue": ("Ding et al. force-fatigue model under electrical stimulation",
                         "J. Ding, A. S. Wexler, S. A. Binder-Macleod, Mathematical models for fatigue minimization "
                         "during functional electrical stimulation, J. Electromyogr. Kinesiol. 13 (2003) 575-588",
                         BAKIR_SOURCE),
}
METRIC_LABELS = {"a": "a = ∫MA dt (%·s)", "b": "b = ∫MF dt (%·s)", "c": "c = ∫B dt (1)", "a_over_b": "a/b",
                 "a_over_c": "a/c", "a_over_bc": "a/(b·c)"}


@lru_cache(maxsize=1)
def _fonts():
    ttf = Path(get_data_path()) / "fonts" / "ttf"
    pdfmetrics.registerFont(TTFont(FONT, str(ttf / "DejaVuSans.ttf")))
    pdfmetrics.registerFont(TTFont(BOLD, str(ttf / "DejaVuSans-Bold.ttf")))
    pdfmetrics.registerFontFamily(FONT, normal=FONT, bold=BOLD, italic=FONT, boldItalic=BOLD)
    return True


@lru_cache(maxsize=1)
def styles() -> dict[str, ParagraphStyle]:
    _fonts()
    base = getSampleStyleSheet()
    body = ParagraphStyle("body", parent=base["BodyText"], fontName=FONT, fontSize=9.5, leading=13, alignment=TA_LEFT)
    return {
        "title": ParagraphStyle("title", parent=base["Title"], fontName=BOLD, fontSize=18, leading=22),
        "h1": ParagraphStyle("h1", parent=base["Heading1"], fontName=BOLD, fontSize=14, leading=18, spaceBefore=6),
        "h2": ParagraphStyle("h2", parent=base["Heading2"], fontName=BOLD, fontSize=11.5, leading=15, spaceBefore=8),
        "body": body,
        "small": ParagraphStyle("small", parent=body, fontSize=8, leading=10.5),
        "cell": ParagraphStyle("cell", parent=body, fontSize=8, leading=10),
        "verdict_ok": ParagraphStyle("ok", parent=body, fontName=BOLD, textColor=colors.HexColor("#1a7f37")),
        "verdict_fail": ParagraphStyle("fail", parent=body, fontName=BOLD, textColor=colors.HexColor("#b42318")),
    }


def _p(text: str, style: str = "body") -> Paragraph:
    return Paragraph(text, styles()[style])


def _esc(text) -> str:
    return html.escape(str(text))


def _num(x, digits: int = 6) -> str:
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    return f"{x:.{digits}g}"


def _table(rows: list[list], widths: list[float] | None = None, header: bool = True) -> Table:
    cells = [[c if isinstance(c, Paragraph) else _p(_esc(c), "cell") for c in row] for row in rows]
    table = Table(cells, colWidths=widths, repeatRows=1 if header else 0, hAlign="LEFT")
    style = [("GRID", (0, 0), (-1, -1), 0.4, colors.HexColor("#9aa3ad")),
             ("VALIGN", (0, 0), (-1, -1), "TOP"),
             ("TOPPADDING", (0, 0), (-1, -1), 2), ("BOTTOMPADDING", (0, 0), (-1, -1), 2)]
    if header:
        style.append(("BACKGROUND", (0, 0), (-1, 0), colors.HexColor("#e8edf2")))
    table.setStyle(TableStyle(style))
    return table


def _figure(data: dict, baseline: dict | None, others: tuple = (), height_cm: float = 11.0) -> Image:
    width_in, height_in = PAGE_WIDTH / 72.0, height_cm / 2.54
    png = figure_png(lambda fig: draw_strategy(fig, data, baseline, others), width_in, height_in, FIGURE_DPI)
    return Image(io.BytesIO(png), width=PAGE_WIDTH, height=height_cm * cm)


# ----------------------------------------------------------------------------------------
# the parts of a problem's report


def _model_parameters(model: str) -> list[tuple]:
    """(name, default, unit, description) of the model's scalar parameters, from the Modelica source."""
    return [(v.name, v.start, v.unit or "", v.description) for v in flat_model(model).variables
            if v.role == "parameter" and "[" not in v.name and v.start_expr is None]


def parameters_section(data: dict) -> list:
    overrides = data["problem"]["model"].get("parameters", {})
    rows = [["parameter", "value", "unit", "description"]]
    for name, default, unit, description in _model_parameters(data["model"]):
        value = overrides.get(name, default)
        rows.append([name, _num(value, 6) + (" (set by the problem)" if name in overrides else ""), unit,
                     description])
    declared = declaration(data["model"])
    if declared.pulse is not None:
        arrays = [declared.pulse.times, *(q.array for q in declared.pulse.quantities.values())]
        units = [declared.unit(declared.pulse.times), *(q.unit or "1" for q in declared.pulse.quantities.values())]
        rows.append([", ".join(f"{a}[i]" for a in arrays), "the pulse train below", ", ".join(units),
                     "pulse times and " + ", ".join(declared.pulse.quantities)])
    for control in declared.controls:
        rows.append([control, "the strategy below", declared.unit(control), declared.description(control)])
    return [_p("Model parameters", "h2"), _table(rows, [3.2 * cm, 3.6 * cm, 2.2 * cm, PAGE_WIDTH - 9 * cm])]


def problem_section(data: dict) -> list:
    from fatigue_opt.kinds import kind_of

    rows = kind_of(data["model"]).problem_rows(data)
    solver = data["solver"]
    gradient = "" if data["status"] == "evaluated" else f"; {solver.get('gradient', '')}"
    rows.append(["solver", f"{solver.get('method', '')}; integrator tolerance "
                           f"{solver.get('tolerances', {}).get('integrator', '')}{gradient}"])
    return [_p("The problem", "h2"), _table(rows, [3.0 * cm, PAGE_WIDTH - 3.0 * cm], header=False)]


def numbers_section(data: dict, baseline: dict | None) -> list:
    problem = data["problem"]
    published_name = problem.get("meta", {}).get("published")
    from fatigue_opt.kinds import kind_of

    kind = kind_of(data["model"])
    if kind.NAME == "effort" and not kind.thesis(data):  # the declared outputs at T, in their units
        head = ["quantity", "this strategy"] + (["baseline"] if baseline else [])
        rows = [head, ["objective J", _num(data["objective"], 8)] + ([_num(baseline["objective"], 8)] if baseline else [])]
        for label, value, base, unit in kind.table_rows(data, baseline):
            rows.append([f"{label} ({unit or '1'})", _num(value, 7)] + ([_num(base, 7)] if baseline else []))
        note = "The weighted outputs are the FMU's running integrals at T; J = Σ w·x(T)."
    elif kind.NAME == "effort":
        head = ["quantity", "this strategy"] + (["baseline"] if baseline else [])
        published = thesis_metrics(published_name) if published_name in THESIS_TABLE else None
        if published:
            head.append(f"published ({published_name}, Table {THESIS_TABLE[published_name][6]})")
        rows = [head, ["objective J"] + [_num(data["objective"], 8)] +
                ([_num(baseline["objective"], 8)] if baseline else []) + (["–"] if published else [])]
        for key in METRIC_KEYS:
            row = [METRIC_LABELS[key], _num(data["metrics"].get(key))]
            if baseline:
                row.append(_num(baseline["metrics"].get(key)))
            if published:
                row.append(_num(published[key]))
            rows.append(row)
        note = ("Metrics are the FMU's own running integrals; the thesis used the trapezoidal rule on its "
                "solver's output (see the Findings of the reproduction for the differences).")
    else:
        head = ["quantity at T", "this train"] + (["baseline"] if baseline else [])
        rows = [head]
        from fatigue_opt.kinds.pulses import final_values

        for name, unit, scale in final_values(data["model"]):  # the declared outputs, in their display units
            if name not in data["final_state"]:
                continue
            row = [f"{name} ({unit or '1'})", _num(scale * data["final_state"][name], 7)]
            if baseline:
                row.append(_num(scale * baseline["final_state"][name], 7))
            rows.append(row)
        rows.insert(1, ["objective J"] + [_num(data["objective"], 8)] + ([_num(baseline["objective"], 8)] if baseline else []))
        note = (f"Best published F(T) for n = 8, T = 0.4 s, I_m = 10 ms: {BAKIR_BEST} N (Bocop); MATLAB fmincon "
                "315.6 N; indirect method 337.8 N.") if published_name == "bakir" else ""
    widths = [4.2 * cm] + [(PAGE_WIDTH - 4.2 * cm) / (len(rows[0]) - 1)] * (len(rows[0]) - 1)
    return [_p("The numbers", "h2"), _table(rows, widths)] + ([_p(note, "small")] if note else [])


def certificate_section(data: dict) -> list:
    certificate = data.get("certificate")
    if not certificate:
        return [_p("Optimality certificate", "h2"), _p("Not checked (run fatigue-opt check).")]
    if certificate["verdict"] == UNCHECKED:
        return [_p("Optimality certificate", "h2"),
                _p(f"Not re-checked: the certificate stored in the result file (verdict "
                   f"{_esc(certificate['stored_verdict'])}) could not be computed again, so it is not shown and "
                   f"does not hold for this report.", "verdict_fail"),
                _p(_esc(certificate["reason"]), "small")]
    verdict = certificate["verdict"]
    flow = [_p("Optimality certificate: necessary conditions", "h2"),
            _p(f"Verdict: the necessary conditions {'HOLD' if verdict == 'holds' else 'FAIL'}.",
               "verdict_ok" if verdict == "holds" else "verdict_fail"),
            _p(_esc(certificate.get("method", "")), "small")]
    rows = [["condition", "residual", "tolerance", "verdict"]]
    for c in certificate["conditions"]:
        rows.append([_p(f"<b>{_esc(c['name'])}</b><br/>{_esc(c['description'])}", "cell"), _num(c["residual"], 3),
                     _num(c["tolerance"], 2) if c["verdict"] != "info" else "–", c["verdict"]])
    flow.append(_table(rows, [PAGE_WIDTH - 7.2 * cm, 2.4 * cm, 2.4 * cm, 2.4 * cm]))
    published = certificate.get("published")
    if published:
        flow.append(_p(f"Published strategy — {_esc(published['strategy'])}: "
                       f"<b>{'could be optimal' if published['could_be_optimal'] else 'cannot be optimal'}</b>: "
                       f"{_esc(published['reason'])}.", "body"))
    return flow


def reading_section(data: dict, baseline: dict | None) -> list:
    return [_p("Reading the strategy", "h2")] + [_p(_esc(line)) for line in read_strategy(data, baseline)]


def reproducibility_section(data: dict, command: str | None) -> list:
    solver = data["solver"]
    versions = ", ".join(f"{k} {v}" for k, v in data.get("versions", {}).items())
    rows = [["regenerate with", command or data.get("command", "")], ["result created", data.get("created", "")],
            ["FMU", f"{Path(solver.get('fmu', '')).name}, SHA-256 {solver.get('fmu_sha256', '')}"],
            ["versions", versions], ["solver", f"status {solver.get('status')}, {solver.get('iterations', 0)} iterations, "
                                               f"{solver.get('wall_time', 0):.3g} s"]]
    return [_p("Reproducibility", "h2"), _table(rows, [3.0 * cm, PAGE_WIDTH - 3.0 * cm], header=False)]


def problem_flowables(data: dict, baseline: dict | None, command: str | None = None, heading: str | None = None,
                      full: bool = True) -> list:
    meta = data["problem"]["meta"]
    title = heading or meta.get("title") or meta["name"]
    status = data["status"]
    flow = [_p(_esc(title), "h1"), _p(f"Status: <b>{_esc(status)}</b> — {_esc(data.get('message', ''))}", "small")]
    flow += problem_section(data)
    flow += [_p("The strategy", "h2"), _figure(data, baseline)]
    flow += numbers_section(data, baseline)
    flow += reading_section(data, baseline)
    flow += certificate_section(data)
    if full:
        flow += parameters_section(data)
        flow += reproducibility_section(data, command)
    return flow


# ----------------------------------------------------------------------------------------
# documents


def _on_page(title: str):
    def draw(canvas, doc):
        canvas.saveState()
        canvas.setFont(FONT, 7.5)
        canvas.setFillColor(colors.HexColor("#59636e"))
        canvas.drawString(2 * cm, 1.2 * cm, f"{title} — fatigue-opt")
        canvas.drawRightString(A4[0] - 2 * cm, 1.2 * cm, f"page {doc.page}")
        canvas.restoreState()
    return draw


def _build(path: Path, title: str, flow: list):
    """Write the PDF to a temporary name beside `path`, then rename it over `path`."""
    _fonts()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_partials(path)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        doc = SimpleDocTemplate(str(partial), pagesize=A4, leftMargin=2 * cm, rightMargin=2 * cm, topMargin=1.8 * cm,
                                bottomMargin=1.8 * cm, title=title, author="fatigue-opt",
                                subject="strategy report")
        doc.build(flow, onFirstPage=_on_page(title), onLaterPages=_on_page(title))
        partial.replace(path)
    finally:
        if partial.exists():
            partial.unlink()


def _remove_stale_partials(path: Path):
    """Remove the partial files of `path` left by writers that were killed (their process is gone)."""
    for partial in path.parent.glob(f".{glob.escape(path.name)}.*.partial"):
        pid = partial.name[len(path.name) + 2:-len(".partial")]
        if pid.isdigit() and not _running(int(pid)):
            partial.unlink(missing_ok=True)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except (ProcessLookupError, OverflowError):
        return False
    except PermissionError:  # another user's
        return True
    return True


def _title_block(title: str, model: str) -> list:
    name, model_source, study = MODEL_SOURCES.get(model) or _declared_source(model)
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return [_p(_esc(title), "title"), _p(f"Report of {date}", "small"),
            _p(f"<b>Model</b>: {_esc(name)} — {_esc(model_source)}.", "body"),
            _p(f"<b>Study</b>: {_esc(study)}.", "body"), Spacer(1, 0.3 * cm)]


def _declared_source(model: str) -> tuple[str, str, str]:
    """(name, source, study) of a model the seed studies do not cover: its Modelica description
    and the first paragraph of its Documentation, which cites the paper."""
    import re

    flat = flat_model(model)
    first = re.search(r"<p>(.*?)</p>", flat.documentation, re.S)
    source = html.unescape(re.sub(r"<[^>]+>", "", first.group(1))) if first else ""
    return flat.description, " ".join(source.split()).rstrip(".:;,"), "the problem file's own"


def write_problem_report(data: dict, path: Path, baseline: dict | None = None, command: str | None = None,
                         fmu_dir: Path | None = None):
    """The report of one result; a certificate read from a file is computed again first
    (certify.trust), against the FMUs in `fmu_dir`."""
    meta = data["problem"]["meta"]
    data = checked(data, fmu_dir, meta["name"])
    title = meta.get("title") or meta["name"]
    flow = _title_block(title, data["model"])
    flow += problem_flowables(data, baseline, command, heading="Optimal strategy" if data["status"] != "evaluated"
                              else "Simulated strategy")
    _build(path, title, flow)


def write_reproduction_report(rep, path: Path):
    """All problems of a reproduction in one document: comparison tables, then a page each."""
    model = next(iter(rep.results.values()))["model"]
    title = ("Reproduction of the thesis' sustained-force strategies" if rep.name == "thesis"
             else "Reproduction of Bakir et al.'s optimal pulse trains")
    flow = _title_block(title, model)
    if not rep.complete:
        flow.append(_p("This reproduction was interrupted: it covers the problems finished before.", "verdict_fail"))
    flow += (_thesis_tables(rep) if rep.name == "thesis" else _bakir_tables(rep))
    findings = [f for f in rep.tables.get("findings", "").split("\n") if f]
    if findings:
        flow += [_p("Findings", "h2")] + [_p("• " + _esc(f)) for f in findings]
    baseline = _baseline_of(rep)
    for name, data in rep.results.items():
        if baseline is not None and data is baseline:
            continue
        flow.append(PageBreak())
        flow += problem_flowables(data, _rebased(baseline, data), heading=f"{name}", full=False)
    if baseline is not None:
        flow.append(PageBreak())
        flow += problem_flowables(baseline, None, heading=_label(baseline), full=False)
    first = next(iter(rep.results.values()))
    flow += [PageBreak()] + parameters_section(first) + reproducibility_section(
        first, f"fatigue-opt reproduce {rep.name} --out {rep.out_dir} --report {path}")
    _build(path, title, flow)


def _label(data: dict) -> str:
    return data["problem"]["meta"]["name"]


def _rebased(baseline: dict | None, data: dict) -> dict | None:
    """The baseline with its objective J computed under the weights of `data`'s problem."""
    if baseline is None:
        return None
    from fatigue_opt.problems import problem_from_dict

    problem = problem_from_dict(data["problem"], "result")
    if problem.kind == "effort":
        from fatigue_opt.solvers.effort import terminal_weights

        weights = terminal_weights(problem)
        if problem.exponents != {"MA": 1.0, "MF": 1.0}:
            return {**baseline, "objective": None}  # its running integrals have other exponents
    else:
        weights = problem.weights
    return {**baseline, "objective": sum(w * baseline["final_state"][s] for s, w in weights.items())}


def _baseline_of(rep) -> dict | None:
    if rep.name == "thesis":
        return rep.results.get("no strategy (B = 10)")
    return rep.results.get("published: initial")


def _thesis_tables(rep) -> list:
    rows_a = [["objective (wA, wF, wB)", "a published", "a", "b published", "b", "c published", "c"]]
    rows_b = [["objective", "a/b pub.", "a/b", "a/c pub.", "a/c", "a/(bc) pub.", "a/(bc)"]]
    rows_c = [["objective", "J (certified)", "J of the baseline", "J of the published strategy at most",
               "conditions"]]
    for r in rep.rows:
        p, q = r["published"], r["recomputed"]
        name = f"{r['name']} {tuple(r['weights'])}"
        rows_a.append([name] + [_num(v, 5) for k in ("a", "b", "c") for v in (p[k], q[k])])
        rows_b.append([r["name"]] + [_num(v, 4) for k in ("a_over_b", "a_over_c", "a_over_bc") for v in (p[k], q[k])])
        rows_c.append([r["name"], _num(r["J"], 8), _num(r.get("J_baseline"), 8), _num(r["J_published_at_most"], 7),
                       r["verdict"]])
    w = PAGE_WIDTH
    return [_p("Tables 4-1 to 4-4: published and recomputed", "h2"),
            _p("Published: Chiu (2023), MATLAB bvp5c, no bound on B. Recomputed: this tool, B ≥ 0, B piecewise "
               "constant on 300 intervals, certified by the necessary conditions. 'J of the published strategy at "
               "most' follows from its metrics alone (∫B² dt ≥ c²/T).", "small"),
            _table(rows_a, [4.0 * cm] + [(w - 4.0 * cm) / 6] * 6), Spacer(1, 0.2 * cm),
            _table(rows_b, [4.0 * cm] + [(w - 4.0 * cm) / 6] * 6), Spacer(1, 0.2 * cm),
            _table(rows_c, [3.4 * cm, 3.1 * cm, 3.1 * cm, 3.6 * cm, w - 13.2 * cm])]


def _bakir_tables(rep) -> list:
    rows = [["train", "source", "F(T) published (N)", "F(T) by the FMU (N)", "pulse times (ms)", "conditions"]]
    for r in rep.rows:
        rows.append([r["name"], r["source"], _num(r["published_F"], 5), _num(r["F"], 7),
                     ", ".join(f"{1000 * t:.1f}" for t in r["times"]), r["verdict"]])
    w = PAGE_WIDTH
    return [_p("Tables 1-2: published trains through the FMU, and the optima", "h2"),
            _p(f"Published: {BAKIR_SOURCE} (n = 8, T = 0.4 s, I_m = 10 ms, η = 1). 'F(T) by the FMU' simulates each "
               "published train; 'conditions' is the verdict of the necessary conditions (Theorem 2.4) for the "
               "pulse-times problem.", "small"),
            _table(rows, [3.3 * cm, 2.2 * cm, 2.1 * cm, 2.1 * cm, w - 12.2 * cm, 2.5 * cm])]

