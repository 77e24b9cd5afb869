"""The desktop tool, driven through its real widgets under QT_QPA_PLATFORM=offscreen (and, run
again by test_gui_xserver.py, on a real X server)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6.QtCore import QSettings, Qt, QTimer  # noqa: E402

from fatigue_opt.gui.main_window import MainWindow  # noqa: E402
from fatigue_opt import paths  # noqa: E402
from fatigue_opt.problems import dumps_toml, load_problem, problem_to_dict  # noqa: E402

RUN_TIMEOUT = 120_000  # ms
GIVEN_FMUS = os.environ.get("FATIGUE_OPT_TEST_FMUS")  # test_gui_xserver.py's child run reuses the parent's FMUs

if GIVEN_FMUS:
    @pytest.fixture(scope="session")
    def fmu_dir():
        return Path(GIVEN_FMUS)


@pytest.fixture(autouse=True)
def own_settings(tmp_path):
    """Recent files, directories and the window layout go to a temporary directory, never
    into the user's configuration."""
    QSettings.setPath(QSettings.Format.IniFormat, QSettings.Scope.UserScope, str(tmp_path / "config"))
    yield tmp_path / "config"


@pytest.fixture
def window(qtbot, fmu_dir):
    w = MainWindow(fmu_dir)
    # the edits of a test are not to be saved: no prompt on close
    qtbot.addWidget(w, before_close_func=lambda w: w.setWindowModified(False))
    w.show()
    yield w


def type_into(qtbot, edit, text: str):
    edit.selectAll()
    qtbot.keyClick(edit, Qt.Key.Key_Delete)
    qtbot.keyClicks(edit, text)


def long_pulse_problem(tmp_path) -> Path:
    """bakir_times_amplitudes with 24 pulses over 1.2 s: its six starts take seconds, so that a
    Cancel lands inside the run (the 8-pulse train's end in a fraction of a second)."""
    from dataclasses import replace

    problem = replace(load_problem(paths.PROBLEMS / "bakir_times_amplitudes.toml"), count=24, t_final=1.2, times=None)
    path = tmp_path / "long_train.toml"
    path.write_text(dumps_toml(problem_to_dict(problem)))
    return path


def run_and_wait(qtbot, window) -> dict:
    with qtbot.waitSignal(window.run_finished, timeout=RUN_TIMEOUT) as blocker:
        qtbot.mouseClick(window.run_button, Qt.MouseButton.LeftButton)
    return blocker.args[0]


def test_edit_a_field_run_and_the_metrics_shown_equal_the_result(qtbot, window):
    assert window.open_problem(paths.PROBLEMS / "j1_2b2.toml")
    type_into(qtbot, window.form.edit("control.intervals"), "60")
    assert window.run_button.isEnabled()
    data = run_and_wait(qtbot, window)
    assert data["problem"]["control"]["intervals"] == 60 and len(data["control"]["value"]) == 60
    shown = window.metric_values()
    assert shown["objective J"] == f"{data['objective']:.8g}"
    assert shown["a = ∫MA dt"] == f"{data['metrics']['a']:.8g}"
    assert shown["c = ∫B dt"] == f"{data['metrics']['c']:.8g}"
    assert "HOLD" in window.verdict.text() and data["certificate"]["verdict"] == "holds"


def test_validation_as_you_type_names_the_problem_and_blocks_run(qtbot, window):
    window.open_problem(paths.PROBLEMS / "j1.toml")
    type_into(qtbot, window.form.edit("control.intervals"), "many")
    assert not window.run_button.isEnabled()
    assert "intervals N: expected a whole number" in window.form.status.text()
    type_into(qtbot, window.form.edit("control.intervals"), "300")
    type_into(qtbot, window.form.edit("horizon.t_final"), "-3")
    assert "[horizon] t_final: expected a positive horizon" in window.form.status.text()
    assert not window.run_button.isEnabled()
    type_into(qtbot, window.form.edit("horizon.t_final"), "30")
    assert window.run_button.isEnabled() and window.form.status.text() == "✔ valid"


def test_pulse_form_checks_feasibility(qtbot, window):
    window.open_problem(paths.PROBLEMS / "bakir_times.toml")
    type_into(qtbot, window.form.edit("pulses.count"), "45")
    assert "infeasible" in window.form.status.text() and not window.run_button.isEnabled()


def test_cancel_stops_the_run_promptly_and_keeps_the_best_point(qtbot, window, tmp_path):
    window.open_problem(long_pulse_problem(tmp_path))
    with qtbot.waitSignal(window.run_finished, timeout=RUN_TIMEOUT) as done:
        qtbot.mouseClick(window.run_button, Qt.MouseButton.LeftButton)
        qtbot.waitUntil(lambda: len(window.history) >= 2, timeout=RUN_TIMEOUT)
        qtbot.mouseClick(window.cancel_button, Qt.MouseButton.LeftButton)
    data = done.args[0]
    assert data["status"] == "cancelled"
    assert data["solver"]["starts_finished"] < data["solver"]["starts"]
    assert window.run_button.isEnabled() and not window.cancel_button.isEnabled()


def test_the_convergence_plot_is_drawn_at_most_every_quarter_second_and_shows_the_last_iterations(qtbot, window,
                                                                                                  monkeypatch):
    """A multi-start reports hundreds of iterations a second, and a draw takes about 30 ms of the
    window's thread: drawn at each 5th iteration, the window starved the solve."""
    import time

    from fatigue_opt.gui import main_window

    draws = []
    real = main_window.draw_history
    monkeypatch.setattr(main_window, "draw_history", lambda fig, history: (draws.append(len(history)),
                                                                            real(fig, history)))
    started = time.monotonic()
    for k in range(100):  # as the solve's signals come, for about half a second
        window._on_progress(k + 1, float(k))
        qtbot.wait(5)
    elapsed = time.monotonic() - started
    qtbot.waitUntil(lambda: draws and draws[-1] == 100, timeout=2000)  # the last ones too, soon after
    assert len(draws) <= elapsed / (main_window.HISTORY_REDRAW_MS / 1000) + 2
    line = window.history_canvas.figure.axes[0].lines[0]
    assert list(line.get_ydata()) == [float(k) for k in range(100)]


def test_the_window_stays_responsive_while_solving(qtbot, window):
    window.open_problem(paths.PROBLEMS / "j2.toml")
    ticks = []
    timer = QTimer()
    timer.timeout.connect(lambda: ticks.append(1))
    timer.start(50)
    data = run_and_wait(qtbot, window)
    timer.stop()
    assert data["status"] == "converged"
    wall = data["solver"]["wall_time"]
    assert len(ticks) >= 0.5 * wall / 0.05  # the event loop kept running during the solve


def test_a_bad_problem_file_shows_an_error_dialog(qtbot, window, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[model]\nname = "ThreeCompartment"\n[control]\nintervals = "x"\n')
    assert not window.open_problem(bad)
    dialog = window.last_error
    assert dialog is not None and dialog.isVisible()
    assert str(bad) in dialog.text() and "[control] intervals: expected integer" in dialog.text()
    dialog.close()


def test_a_failed_solve_shows_a_dialog_and_loses_nothing(qtbot, window, monkeypatch):
    from fatigue_opt.gui import solve_worker
    from fatigue_opt.fmu_driver import FmuError

    window.open_problem(paths.PROBLEMS / "j3.toml")
    run_and_wait(qtbot, window)

    def refused(*args, **kw):  # an unknown parameter no longer gets this far: the form refuses it
        raise FmuError("ThreeCompartment.fmu: DoStep refused")

    monkeypatch.setattr(solve_worker, "solve_and_certify", refused)
    with qtbot.waitSignal(window.run_failed, timeout=RUN_TIMEOUT) as failed:
        qtbot.mouseClick(window.run_button, Qt.MouseButton.LeftButton)
    assert "DoStep refused" in failed.args[0]
    assert window.last_error.isVisible() and "DoStep refused" in window.last_error.text()
    assert len(window.runs) == 1 and window.run_list.count() == 1  # the earlier run is kept


def test_runs_are_kept_and_compared_side_by_side(qtbot, window):
    window.open_problem(paths.PROBLEMS / "j1.toml")
    first = run_and_wait(qtbot, window)
    window.open_problem(paths.PROBLEMS / "j1_2b2.toml")
    second = run_and_wait(qtbot, window)
    window.run_list.item(0).setCheckState(Qt.CheckState.Checked)
    table = window.compare_table
    assert table.rowCount() == 2
    names = {table.item(r, 0).text() for r in range(2)}
    assert names == {first["problem"]["meta"]["name"], second["problem"]["meta"]["name"]}
    assert len(window.compare_canvas.figure.axes[0].lines) == 2  # both efforts overlaid


def test_export_report_writes_a_pdf_with_the_numbers(qtbot, window, tmp_path):
    from pypdf import PdfReader

    window.open_problem(paths.PROBLEMS / "bakir_amplitudes.toml")
    data = run_and_wait(qtbot, window)
    path = tmp_path / "report.pdf"
    assert window.export_report(path)
    text = "\n".join(p.extract_text() for p in PdfReader(str(path)).pages)
    assert f"{data['objective']:.8g}" in text and "HOLD" in text


def test_open_and_save_files(qtbot, window, tmp_path, thesis_run):
    assert window.open_result(thesis_run.directories["J2"] / "result.json")
    assert window.metric_values()["objective J"] == f"{thesis_run.results['J2']['objective']:.8g}"
    window.open_problem(paths.PROBLEMS / "j2_2mf.toml")
    saved = tmp_path / "saved.toml"
    assert window.save_problem(saved)
    assert problem_to_dict(load_problem(saved)) == problem_to_dict(load_problem(paths.PROBLEMS / "j2_2mf.toml"))


def test_seed_menu_lists_every_shipped_problem(window):
    titles = [a.text() for a in window.seed_menu.actions()]
    assert len(titles) == len(list(paths.PROBLEMS.glob("*.toml")))
    window.seed_menu.actions()[0].trigger()
    assert window.form.status.text() == "✔ valid"


def test_gui_command_solves_saves_a_screenshot_and_exits(fmu_dir, tmp_path):
    shot = tmp_path / "window.png"
    done = subprocess.run([sys.executable, "-m", "fatigue_opt.cli", "--fmu-dir", str(fmu_dir), "gui",
                           str(paths.PROBLEMS / "j1.toml"), "--run", "--screenshot", str(shot)],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "QT_QPA_PLATFORM": "offscreen", "XDG_CONFIG_HOME": str(tmp_path)})
    assert done.returncode == 0, done.stderr
    from PySide6.QtGui import QImage

    image = QImage(str(shot))
    assert image.width() >= 1000 and image.height() >= 700
