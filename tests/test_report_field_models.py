"""The reports of the field's models read as a clinician reads them: every plotted time axis
labelled, the trains' names whole, widths in µs, a current in mA, the effort certificate in the
model's own control (not the thesis' B), nothing drawn outside the figure."""
from __future__ import annotations

import dataclasses

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from pypdf import PdfReader

from fatigue_opt import paths
from fatigue_opt.api import baseline_result, solve_and_certify
from fatigue_opt.problems import load_problem
from fatigue_opt.report.pdf import PAGE_WIDTH, write_problem_report
from fatigue_opt.report.plotting import draw_strategy
from fatigue_opt.results import solution_to_dict


@pytest.fixture(scope="module")
def reports(fmu_dir, tmp_path_factory):
    """(result, baseline, PDF text) of Ding 2007's widths, tracking and charge problems and a VeltinkRiener
    current problem."""
    out = {}
    for name in ("ding2007_times_widths", "veltink_current", "ding2007_tracking", "ding2007_charge",
                 "marion2013_times"):
        problem = load_problem(paths.PROBLEMS / f"{name}.toml")
        solution, data = solve_and_certify(problem, fmu_dir)
        base = baseline_result(problem, fmu_dir)
        path = tmp_path_factory.mktemp("report") / f"{name}.pdf"
        write_problem_report(data, path, base)
        text = " ".join(" ".join(page.extract_text().split()) for page in PdfReader(str(path)).pages)
        out[name] = data, base, text
    # XiaFreyLaw's target load, evaluated at a constant 25 % (its optimization takes a minute)
    problem = dataclasses.replace(load_problem(paths.PROBLEMS / "xia_load.toml"), fixed=25.0)
    solution, data = solve_and_certify(problem, fmu_dir)
    path = tmp_path_factory.mktemp("report") / "xia.pdf"
    write_problem_report(data, path, None)
    out["xia_load"] = data, None, " ".join(" ".join(page.extract_text().split()) for page in PdfReader(str(path)).pages)
    return out


def _report_figure(data: dict, baseline: dict) -> tuple[Figure, object]:
    """The figure at the report's size (PAGE_WIDTH wide, 11 cm high), drawn."""
    fig = Figure(figsize=(PAGE_WIDTH / 72.0, 11.0 / 2.54))
    canvas = FigureCanvasAgg(fig)
    draw_strategy(fig, data, baseline)
    canvas.draw()
    return fig, canvas.get_renderer()


@pytest.mark.parametrize("name", ["ding2007_times_widths", "veltink_current", "ding2007_tracking"])
def test_nothing_of_the_figure_is_drawn_outside_it(reports, name):
    data, base, _ = reports[name]
    fig, renderer = _report_figure(data, base)
    for ax in fig.axes:
        tight, box = ax.get_tightbbox(renderer), fig.bbox
        assert box.x0 - 1 <= tight.x0 and tight.x1 <= box.x1 + 1 and box.y0 - 1 <= tight.y0 and tight.y1 <= box.y1 + 1, \
            (ax.get_ylabel(), ax.get_title())


def test_every_time_axis_with_ticks_is_labelled_and_the_trains_are_named_whole(reports):
    data, base, _ = reports["ding2007_times_widths"]
    fig, _ = _report_figure(data, base)
    for ax in fig.axes:
        shown = [t.get_text() for t in ax.get_xticklabels() if t.get_visible() and t.get_text()]
        if shown:  # the force panel too, not only the two small ones below it
            assert ax.get_xlabel() == "time t (ms)", ax.get_ylabel()
    raster = fig.axes[0]
    names = [t.get_text().replace("\n", " ") for t in raster.get_yticklabels()]
    assert sorted(names) == sorted([data["problem"]["meta"]["name"], "baseline: " + base["problem"]["meta"]["name"]])


def test_widths_are_read_in_microseconds(reports):
    data, _, text = reports["ding2007_times_widths"]
    low, high = data["problem"]["pulses"]["bounds"]["widths"]  # s, in the problem file
    assert f"widths in [{low * 1e6:g}, {high * 1e6:g}] µs" in text
    widths = data["pulses"]["widths"]
    if all(w >= high - 1e-9 for w in widths):
        assert f"All widths sit at their upper bound, {high * 1e6:.4g} µs" in text
    assert f"{high:g} s" not in text  # nowhere in seconds


def test_a_charge_of_amplitudes_times_widths_is_weighted_per_microsecond(reports):
    data, _, text = reports["ding2007_charge"]
    weight = data["problem"]["objective_pulses"]["charge"]["weight"]  # per second of amplitude times width
    assert f"maximize F(T) − {weight / 1e6:g}·Σ_i amplitudes·widths (µs)" in text


def test_the_effort_report_speaks_of_the_models_control_in_its_display_unit(reports):
    data, base, text = reports["veltink_current"]
    upper = data["problem"]["control"]["upper"]
    assert f"I ≤ {1000 * upper:g} mA" in text  # the bounds, in mA
    peak = 1000 * max(data["control"]["value"])
    assert f"I peaks at {peak:.4g} mA" in text
    assert f"constant I = {1000 * data['problem']['control']['initial']:g} mA (the start)" in text
    assert f"largest distance of I outside [0, {upper:g}] A" in text  # the certificate keeps SI
    assert "dH/dI" in text and "dH/dB" not in text and "|B|max" not in text and "of B outside" not in text
    assert "(abnormal: )" not in text and ":." not in text


def test_the_tracking_target_is_drawn_with_the_force(reports):
    import numpy as np

    data, base, _ = reports["ding2007_tracking"]
    tracking = data["problem"]["objective_pulses"]["tracking"]
    fig, _ = _report_figure(data, base)
    force = next(ax for ax in fig.axes if ax.get_ylabel() == "force F (N)")
    target = next(line for line in force.get_lines() if line.get_label() == "target of the tracking")
    assert np.array_equal(target.get_xdata(), 1000 * np.array(tracking["target_times"]))  # ms, as the time axis
    assert np.array_equal(target.get_ydata(), tracking["target_values"])


def test_motor_units_and_target_loads_are_shown_in_percent(reports):
    """Xia's TL, MA, MF, MR are declared in 1 (percent is no Modelica unit), their integrals in s;
    the report writes % and %·s, and the certificate speaks of TL."""
    data, _, text = reports["xia_load"]
    upper = data["problem"]["control"]["upper"]
    assert f"TL ≤ {upper:g} %" in text and "fixed: TL = 25 %" in text
    assert "MA(T) (%)" in text and "a(T) (%·s)" in text
    assert f"a(T) = {data['final_state']['a']:.6g} %·s (weight 1)" in text
    assert "dH/dTL" in text and "of TL outside" in text and "dH/dB" not in text
    fig, _ = _report_figure(data, None)
    assert fig.axes[0].get_ylabel() == "TL (%)"
    assert any(ax.get_ylabel() == "MA, MF, MR, RC (%)" for ax in fig.axes)


def test_the_tracking_target_is_written_in_the_outputs_unit(reports):
    data, _, text = reports["ding2007_tracking"]
    tracking = data["problem"]["objective_pulses"]["tracking"]
    points = ", ".join(f"({a:g} s, {v:g} N)" for a, v in zip(tracking["target_times"], tracking["target_values"]))
    assert f"(F(t) − the line through {points})² dt" in text


@pytest.mark.parametrize("names", [None, ("hmed2018 times and intensities", "baseline: initial train of Bakir et al."),
                                   ("a train whose name runs on for a good sixty characters or more", "baseline")])
def test_the_rasters_row_labels_do_not_overlap(reports, names):
    data, base, _ = reports["ding2007_times_widths"]
    if names is not None:  # the same trains under other names
        data = {**data, "problem": {**data["problem"], "meta": {**data["problem"]["meta"], "name": names[0]}}}
        base = {**base, "problem": {**base["problem"], "meta": {**base["problem"]["meta"], "name": names[1]}}}
    fig, renderer = _report_figure(data, base)
    boxes = [t.get_window_extent(renderer) for t in fig.axes[0].get_yticklabels() if t.get_text()]
    assert len(boxes) == 2
    assert not boxes[0].overlaps(boxes[1]), boxes
    axes = fig.axes[0].get_window_extent(renderer)
    assert all(axes.y0 - 1 <= b.y0 and b.y1 <= axes.y1 + 1 for b in boxes), (axes.bounds, boxes)  # beside its panel


def test_the_knee_angle_at_T_is_in_the_table_in_degrees(reports):
    """Marion 2013's objective is theta(T), declared in rad and shown in deg: the table has it
    (and omega), and the optimum extends the knee further than the even train."""
    import math

    data, base, text = reports["marion2013_times"]
    theta, theta_base = (180 / math.pi * d["final_state"]["theta"] for d in (data, base))
    assert f"theta (deg) {theta:.7g} {theta_base:.7g}" in text
    assert "omega (deg/s)" in text
    assert theta < theta_base  # a smaller flexion angle: more extension
    assert f"The objective weighs theta(T) = {theta:.5g} deg (weight -1; the baseline {theta_base:.5g} deg)." in text
