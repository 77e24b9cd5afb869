"""A session directory in the desktop tool (headless: QT_QPA_PLATFORM=offscreen): the report's
figures drawn from the file's numbers, and the strategies side by side."""
from __future__ import annotations

import json

import numpy as np
import pytest

from fatigue_opt.session_problem import session_from_dict
from fatigue_opt.solvers import session as S

pytest.importorskip("pytestqt")

SESSION = {"meta": {"name": "gui_session"}, "model": {"name": "DingForceFatigue"},
           "session": {"trains": 3, "on": 0.4, "rest": 1.0}, "pulses": {"frequency": 10.0},
           "task": {"force": 60.0, "window": [0.25, 0.4]}, "horizon": {"trains_ahead": 1}}


@pytest.fixture(scope="module")
def session_dir(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("session")
    S.solve_session_to(session_from_dict(SESSION, "gui_session.toml"), out, fmu_dir)
    return out


def test_session_view_draws_the_saved_trains(qtbot, fmu_dir, session_dir):
    from fatigue_opt.gui.main_window import MainWindow

    data = json.loads((session_dir / "session.json").read_text())
    window = MainWindow(fmu_dir)
    qtbot.addWidget(window)
    view = window.open_session(session_dir)
    qtbot.addWidget(view)
    assert [view.tabs.tabText(k) for k in range(view.tabs.count())] == ["Task per train", "Fatigue", "Pulses",
                                                                        "Baselines"]
    assert "3 of 3 trains, status complete" in view.header.text() and "not checked" in view.header.text()
    # force per train against the task: the receding horizon's line is the least stored F of each train
    top = view.canvases["Task per train"].figure.axes[0]
    line = next(l for l in top.get_lines() if l.get_label() == "receding horizon")
    assert np.array_equal(line.get_ydata(), [min(t["checks"]) for t in data["trains"]])
    assert any(l.get_label() == "task: F ≥ 60 N" and l.get_ydata()[0] == 60.0 for l in top.get_lines())
    # fatigue states across the session: A, Km and tau1 after each rest, one line per strategy
    fatigue = view.canvases["Fatigue"].figure.axes
    assert [ax.get_title() for ax in fatigue[:3]] == ["A (N/s)", "Km (1)", "tau1 (s)"]
    km = next(l for l in fatigue[1].get_lines() if l.get_label() == "receding horizon")
    assert np.array_equal(km.get_ydata(), [t["end_state"]["Km"] for t in data["trains"]])
    assert len(fatigue[0].get_lines()) == 1 + len(data["baselines"])
    # the raster: one mark per pulse given
    raster = view.canvases["Pulses"].figure.axes[0].collections[0]
    given = sum(a > 0 for t in data["trains"] for a in t["amplitudes"])
    assert len(raster.get_offsets()) == given
    # the baselines side by side: a row per strategy, trains meeting the task from the file
    assert view.table.rowCount() == 1 + len(data["baselines"])
    rows = {view.table.item(i, 0).text(): view.table.item(i, 1).text() for i in range(view.table.rowCount())}
    for name, baseline in data["baselines"].items():
        assert rows[name] == f"{sum(t['met'] for t in baseline['trains'])}/3"
    assert view.saved is not None and view.saved.rowCount() == len(data["baselines"])


def test_a_directory_without_a_session_is_refused_with_the_reason(qtbot, fmu_dir, tmp_path):
    from fatigue_opt.gui.main_window import MainWindow

    window = MainWindow(fmu_dir)
    qtbot.addWidget(window)
    assert window.open_session(tmp_path) is None
    assert "no session file here" in window.last_error.text()
    (tmp_path / "session.json").write_text(json.dumps({"format": "fatigue-opt result"}))
    assert window.open_session(tmp_path) is None
    assert "not a session file" in window.last_error.text()


def test_session_report_prints_the_strategies_of_the_file(session_dir, tmp_path):
    """The PDF (fatigue-opt session --report): the table rows are the file's numbers, the fatigue
    saved against each baseline is there, and the figures are pages of it."""
    from pypdf import PdfReader

    from fatigue_opt.report.session import write_session_report

    data = json.loads((session_dir / "session.json").read_text())
    path = tmp_path / "session.pdf"
    write_session_report(data, path)
    text = " ".join(" ".join(p.extract_text().split()) for p in PdfReader(str(path)).pages)
    assert "Strategies side by side" in text and "Fatigue saved by the receding horizon" in text
    assert "Fatigue states across the session" in text and "Pulses of the chosen trains" in text
    pulses = sum(a > 0 for t in data["trains"] for a in t["amplitudes"])
    A_lost = data["start_state"]["A"] - data["trains"][-1]["end_state"]["A"]
    assert f"3/3 none {pulses} " in text  # the receding horizon's row (its name wraps in the cell)
    assert f"{A_lost:.5g}" in text
    for name, baseline in data["baselines"].items():
        lost = data["start_state"]["A"] - baseline["trains"][-1]["end_state"]["A"]
        assert f"{lost - A_lost:.5g}" in text, name


def test_a_stored_session_certificate_is_shown_as_a_claim(qtbot, fmu_dir, session_dir, tmp_path):
    """A session's check replays every train and certifies every window (a minute for 6 trains
    at K = 3): the view does not run it, so it must not show the file's verdict as its own."""
    from fatigue_opt.gui.main_window import MainWindow

    copy = tmp_path / "session"
    copy.mkdir()
    data = json.loads((session_dir / "session.json").read_text())
    data["certificate"] = {"verdict": "holds", "conditions": []}  # as an edited file may claim
    (copy / "session.json").write_text(json.dumps(data))
    window = MainWindow(fmu_dir)
    qtbot.addWidget(window)
    view = window.open_session(copy)
    qtbot.addWidget(view)
    assert "holds as stored, not re-checked here (fatigue-opt check DIR/session.json computes it)" in \
        view.header.text()
