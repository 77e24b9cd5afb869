"""The desktop tool as people use it every day, driven by real key and mouse events (QTest on
the window and its widgets). Runs offscreen in the main suite and again on a real X server
(test_gui_xserver.py starts Xvfb and runs this module with QT_QPA_PLATFORM=xcb)."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6.QtCore import QMimeData, QPointF, Qt, QTimer, QUrl  # noqa: E402
from PySide6.QtGui import QColor, QDragEnterEvent, QDropEvent, QPalette  # noqa: E402
from PySide6.QtWidgets import (QAbstractButton, QApplication, QCheckBox, QComboBox, QDialogButtonBox,  # noqa: E402
                               QFileDialog, QLabel, QLineEdit, QMessageBox, QPushButton)

from fatigue_opt.gui import settings  # noqa: E402
from fatigue_opt.gui.field_docs import model_variables  # noqa: E402
from fatigue_opt.gui.main_window import MainWindow  # noqa: E402
from fatigue_opt.gui.theme import INVALID_FIELD, LIGHT, contrast, text_color  # noqa: E402
from test_gui import GIVEN_FMUS, RUN_TIMEOUT, own_settings, run_and_wait, type_into, window  # noqa: E402,F401
from fatigue_opt import paths  # noqa: E402
from fatigue_opt.fmu_driver import FmuFile  # noqa: E402
from fatigue_opt.problems import EFFORT_MODEL, PULSE_MODEL, load_problem, problem_to_dict  # noqa: E402

if GIVEN_FMUS:
    from test_gui import fmu_dir  # noqa: F401

CTRL = Qt.KeyboardModifier.ControlModifier
SHIFT = Qt.KeyboardModifier.ShiftModifier


def press(qtbot, window, key, modifier=Qt.KeyboardModifier.NoModifier):
    """A key press on the window, as a keyboard gives it (shortcuts act in the active window)."""
    window.activateWindow()
    qtbot.waitUntil(window.isActiveWindow)
    qtbot.keyClick(window, key, modifier)


def choose_in_file_dialog(qtbot, window, path: Path):
    """In the file dialog the window has opened (in the last directory, path's), type the file's
    name and click Open or Save."""
    dialog = window.dialog
    assert isinstance(dialog, QFileDialog) and dialog.isVisible()
    assert Path(dialog.directory().absolutePath()) == path.parent.resolve()
    type_into(qtbot, dialog.findChild(QLineEdit, "fileNameEdit"), path.name)
    buttons = dialog.findChild(QDialogButtonBox)
    accept = next(b for b in buttons.buttons() if buttons.buttonRole(b) == QDialogButtonBox.ButtonRole.AcceptRole)
    qtbot.mouseClick(accept, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not dialog.isVisible())


def answer_next_box(qtbot, button):
    """Click `button` of the next modal message box (close prompts block until answered)."""
    def click():
        box = QApplication.activeModalWidget()
        if not isinstance(box, QMessageBox):
            QTimer.singleShot(50, click)
            return
        qtbot.mouseClick(box.button(button), Qt.MouseButton.LeftButton)

    QTimer.singleShot(50, click)


def click_field(qtbot, window, path: str) -> QLineEdit:
    edit = window.form.edit(path)
    window.left_panel.ensureWidgetVisible(edit)
    qtbot.mouseClick(edit, Qt.MouseButton.LeftButton)
    return edit


def retype(qtbot, edit: QLineEdit, text: str):
    """Select all, delete and type, with the keyboard."""
    qtbot.keyClick(edit, Qt.Key.Key_A, CTRL)
    qtbot.keyClick(edit, Qt.Key.Key_Delete)
    qtbot.keyClicks(edit, text)


# -- the main paths, by keyboard and mouse -------------------------------------------------------


def test_ctrl_o_opens_a_problem_through_the_file_dialog_and_remembers_it(qtbot, window, tmp_path):
    mine, other = tmp_path / "mine", tmp_path / "other"
    mine.mkdir(), other.mkdir()
    problem = mine / "mine.toml"
    problem.write_text((paths.PROBLEMS / "j2.toml").read_text())
    press(qtbot, window, Qt.Key.Key_O, CTRL)  # the first time: in the seed problems
    assert Path(window.dialog.directory().absolutePath()) == paths.PROBLEMS.resolve()
    window.dialog.reject()
    settings.remember_directory(mine)
    press(qtbot, window, Qt.Key.Key_O, CTRL)
    choose_in_file_dialog(qtbot, window, problem)
    assert window.form.edit("meta.name").text() == load_problem(problem).name
    assert window.form.status.text() == "✔ valid"
    assert settings.recent_files()[0] == problem.resolve()
    press(qtbot, window, Qt.Key.Key_S, CTRL | SHIFT)  # save as, into another directory
    window.dialog.setDirectory(str(other))
    choose_in_file_dialog(qtbot, window, other / "copy.toml")
    assert problem_to_dict(load_problem(other / "copy.toml")) == problem_to_dict(load_problem(problem))
    assert settings.last_directory(Path("/")) == other.resolve()
    press(qtbot, window, Qt.Key.Key_O, CTRL)  # the next dialog starts in the last directory
    assert Path(window.dialog.directory().absolutePath()) == other.resolve()
    window.dialog.reject()


def test_edit_with_the_keyboard_run_with_ctrl_r_and_the_status_bar_shows_time_and_iterations(qtbot, window):
    window.open_problem(paths.PROBLEMS / "bakir_times.toml")
    retype(qtbot, click_field(qtbot, window, "meta.name"), "my train")
    assert window.isWindowModified() and window.form.status.text() == "✔ valid"
    with qtbot.waitSignal(window.run_finished, timeout=RUN_TIMEOUT) as done:
        press(qtbot, window, Qt.Key.Key_R, CTRL)
        assert window.actions["cancel"].isEnabled() and not window.actions["run"].isEnabled()
    data = done.args[0]
    assert data["problem"]["meta"]["name"] == "my train" and window.run_list.item(0).text().startswith("my train")
    assert window.iteration_label.text() == f"iteration {data['solver']['iterations']}"
    assert window.time_label.text() == f"solve time {data['solver']['wall_time']:.2f} s"
    assert window.actions["run"].isEnabled() and not window.actions["cancel"].isEnabled()


def test_escape_cancels_a_run_and_keeps_the_best_point(qtbot, window, tmp_path):
    from test_gui import long_pulse_problem

    window.open_problem(long_pulse_problem(tmp_path))
    with qtbot.waitSignal(window.run_finished, timeout=RUN_TIMEOUT) as done:
        press(qtbot, window, Qt.Key.Key_R, CTRL)
        qtbot.waitUntil(lambda: len(window.history) >= 2, timeout=RUN_TIMEOUT)
        assert window.iteration_label.text().startswith("iteration ")
        assert window.iteration_label.text() != "iteration 0"
        press(qtbot, window, Qt.Key.Key_Escape)
    data = done.args[0]
    assert data["status"] == "cancelled"
    assert data["solver"]["starts_finished"] < data["solver"]["starts"]


def test_compare_two_runs_ticked_with_mouse_and_space(qtbot, window):
    window.open_problem(paths.PROBLEMS / "bakir_times.toml")
    first = run_and_wait(qtbot, window)
    window.open_problem(paths.PROBLEMS / "bakir_amplitudes.toml")
    second = run_and_wait(qtbot, window)
    runs = window.run_list
    window.tabs.setCurrentIndex(3)
    qtbot.mouseClick(runs.viewport(), Qt.MouseButton.LeftButton, pos=runs.visualItemRect(runs.item(0)).center())
    qtbot.keyClick(runs, Qt.Key.Key_Space)  # tick the first run
    assert runs.item(0).checkState() == Qt.CheckState.Checked
    qtbot.mouseClick(runs.viewport(), Qt.MouseButton.LeftButton, pos=runs.visualItemRect(runs.item(1)).center())
    assert window.current == 1
    table = window.compare_table
    assert table.rowCount() == 2
    shown = {table.item(r, 0).text(): table.item(r, 1).text() for r in range(2)}
    assert shown == {first["problem"]["meta"]["name"]: f"{first['objective']:.8g}",
                     second["problem"]["meta"]["name"]: f"{second['objective']:.8g}"}
    assert len(window.compare_canvas.figure.axes[1].lines) == 2  # both forces overlaid


def test_ctrl_e_exports_the_pdf_report_through_the_file_dialog(qtbot, window, tmp_path):
    from pypdf import PdfReader

    window.open_problem(paths.PROBLEMS / "bakir_times.toml")
    data = run_and_wait(qtbot, window)
    settings.remember_directory(tmp_path)
    press(qtbot, window, Qt.Key.Key_E, CTRL)
    target = tmp_path / "exported.pdf"
    choose_in_file_dialog(qtbot, window, target)
    text = "\n".join(p.extract_text() for p in PdfReader(str(target)).pages)
    assert f"{data['objective']:.8g}" in text and "HOLD" in text


def test_every_shortcut_is_shown_in_its_menu(window):
    wanted = {"open_problem": "Ctrl+O", "save_problem": "Ctrl+S", "run": "Ctrl+R", "cancel": "Esc",
              "export": "Ctrl+E", "quit": "Ctrl+Q"}
    in_menus = {a for menu in window.menuBar().actions() for a in menu.menu().actions()}
    for key, shortcut in wanted.items():
        action = window.actions[key]
        assert action.shortcut().toString() == shortcut, key
        assert action in in_menus, key


def test_ctrl_s_saves_to_the_opened_file_and_ctrl_q_quits(qtbot, window, tmp_path):
    problem = tmp_path / "edited.toml"
    problem.write_text((paths.PROBLEMS / "j1.toml").read_text())
    window.open_problem(problem)
    retype(qtbot, click_field(qtbot, window, "control.intervals"), "40")
    assert window.isWindowModified()
    press(qtbot, window, Qt.Key.Key_S, CTRL)
    assert load_problem(problem).intervals == 40 and not window.isWindowModified()
    press(qtbot, window, Qt.Key.Key_Q, CTRL)
    qtbot.waitUntil(lambda: not window.isVisible())


# -- remembered, dropped, explained ----------------------------------------------------------------


def test_recent_files_reopen_and_a_vanished_one_is_dropped(qtbot, window, tmp_path):
    kept, gone = tmp_path / "kept.toml", tmp_path / "gone.toml"
    for path in (kept, gone):
        path.write_text((paths.PROBLEMS / "j3.toml").read_text())
        assert window.open_problem(path)
    window.open_problem(paths.PROBLEMS / "j1.toml")
    window._fill_recent_menu()
    assert [a.text() for a in window.recent_menu.actions()] == [str(gone.resolve()), str(kept.resolve())]
    gone.unlink()
    window.recent_menu.actions()[0].trigger()
    assert str(gone.resolve()) in window.last_error.text() and "no such file" in window.last_error.text()
    assert settings.recent_files() == [kept.resolve()]
    window.last_error.close()
    window.recent_menu.actions()[1].trigger()
    assert window.form.edit("meta.name").text() == "J3" and window.problem_path == kept.resolve()


def test_window_geometry_and_splitter_are_restored_in_the_next_session(qtbot, fmu_dir):
    first = MainWindow(fmu_dir)
    qtbot.addWidget(first)
    first.show()
    first.resize(780, 640)  # within the offscreen screen (800x800) as in a real one
    first.splitter.setSizes([300, 800])
    qtbot.wait(50)
    sizes = first.splitter.sizes()
    first.close()
    second = MainWindow(fmu_dir)
    qtbot.addWidget(second)
    second.show()
    qtbot.wait(50)
    assert (second.width(), second.height()) == (780, 640)
    assert second.splitter.sizes() == sizes


def drop(window, path: Path) -> bool:
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(path))])
    point = QPointF(window.width() / 2, window.height() / 2)
    enter = QDragEnterEvent(point, Qt.DropAction.CopyAction, mime, Qt.MouseButton.LeftButton,
                            Qt.KeyboardModifier.NoModifier)
    QApplication.sendEvent(window, enter)
    if not enter.isAccepted():
        return False
    event = QDropEvent(point, Qt.DropAction.CopyAction, mime, Qt.MouseButton.LeftButton,
                       Qt.KeyboardModifier.NoModifier)
    QApplication.sendEvent(window, event)
    return True


def test_drop_a_problem_or_a_result_onto_the_window(qtbot, window, tmp_path, fmu_dir):
    assert drop(window, paths.PROBLEMS / "bakir_fatigue.toml")
    assert window.form.model.currentText() == PULSE_MODEL
    assert window.form.edit("meta.name").text() == load_problem(paths.PROBLEMS / "bakir_fatigue.toml").name
    data = run_and_wait(qtbot, window)
    window.save_result(tmp_path / "saved")
    assert drop(window, tmp_path / "saved" / "result.json")
    assert window.run_list.count() == 2
    assert window.metric_values()["objective J"] == f"{data['objective']:.8g}"
    other = tmp_path / "notes.txt"
    other.write_text("x")
    assert not drop(window, other)  # refused at the door: neither a problem nor a result


def fmu_variable(model: str, name: str) -> str:
    return name if name not in ("t_pulse", "eta") else f"{name}[1]"


@pytest.mark.parametrize("model", [EFFORT_MODEL, PULSE_MODEL])
def test_every_field_has_a_tooltip_with_unit_bounds_and_source(window, fmu_dir, model):
    panel = window.form.effort if model == EFFORT_MODEL else window.form.pulses
    fmu = FmuFile(paths.fmu_path(model, fmu_dir))  # the modelDescription: an independent record of the units
    try:
        for field in panel.fields:
            tip = panel.edits[field.path].toolTip()
            assert field.label in tip and f"[{'.'.join(field.path[:-1])}] {field.path[-1]}" in tip
            if field.kind != "text":
                assert "unit: " in tip and "bounds: " in tip, field.path
            assert "source: " in tip or "paper: " in tip, field.path
            if field.variable is not None:
                variable = model_variables(model)[field.variable]
                assert variable.description in tip and "equation: " in tip and ".mo:" in tip
                declared = fmu.unit(fmu_variable(model, field.variable))
                if field.unit is None:
                    assert f"unit: {declared}" in tip or (declared == "1" and "unit: 1 (dimensionless)" in tip)
    finally:
        fmu.close()
    weight = window.form.pulses.edits[("objective_pulses", "weights", "A")].toolTip()
    assert "unit: s/N" in weight  # a weight on A (N/s) carries the inverse unit


@pytest.mark.parametrize("seed", ["j1.toml", "bakir_times.toml"])
def test_an_empty_field_shows_the_default_the_problem_gets(qtbot, window, seed):
    window.open_problem(paths.PROBLEMS / seed)
    panel = window.form.effort if window.form.model.currentText() == EFFORT_MODEL else window.form.pulses
    checked = 0
    for field in panel.fields:
        edit = panel.edits[field.path]
        if not edit.placeholderText().startswith("default "):
            continue
        before = edit.text()
        type_into(qtbot, edit, "")
        problem = window.form.problem()
        shown = float(edit.placeholderText().removeprefix("default "))
        value = {("horizon", "t_final"): problem.t_final, ("solver", "tolerance"): problem.solver.tolerance,
                 ("solver", "starts"): problem.solver.starts}.get(field.path)
        if value is None:
            section, key = field.path[-2], field.path[-1]
            value = (getattr(problem, key, None) if section in ("control", "pulses")
                     else getattr(problem, field.path[1])[key])
        assert value == shown, field.path
        type_into(qtbot, edit, before)
        checked += 1
    assert checked >= 5


def test_about_box_shows_versions_and_the_fmu_sha(qtbot, window, fmu_dir):
    from importlib import metadata

    import PySide6

    window.menuBar().actions()[-1].menu().actions()[0].trigger()
    box = window.dialog
    assert isinstance(box, QMessageBox) and box.isVisible()
    text = box.informativeText()
    assert f"PySide6 {PySide6.__version__}" in text and f"numpy {metadata.version('numpy')}" in text
    for model in (EFFORT_MODEL, PULSE_MODEL):
        digest = hashlib.sha256(paths.fmu_path(model, fmu_dir).read_bytes()).hexdigest()
        assert f"{model}.fmu SHA-256: {digest}" in text
    box.close()


def test_closing_with_unsaved_changes_asks_and_cancel_keeps_the_window(qtbot, fmu_dir, tmp_path):
    w = MainWindow(fmu_dir)
    qtbot.addWidget(w, before_close_func=lambda w: w.setWindowModified(False))
    w.show()
    problem = tmp_path / "p.toml"
    problem.write_text((paths.PROBLEMS / "j1.toml").read_text())
    w.open_problem(problem)
    assert w.close()  # nothing edited: closes without asking
    w.show()
    retype(qtbot, click_field(qtbot, w, "horizon.t_final"), "20")
    assert "[*]" in w.windowTitle() and w.isWindowModified()
    answer_next_box(qtbot, QMessageBox.StandardButton.Cancel)
    assert not w.close() and w.isVisible()
    assert w.dialog.objectName() == "unsaved"
    answer_next_box(qtbot, QMessageBox.StandardButton.Save)
    assert w.close()
    assert load_problem(problem).t_final == 20.0
    w.show()
    retype(qtbot, click_field(qtbot, w, "horizon.t_final"), "10")
    answer_next_box(qtbot, QMessageBox.StandardButton.Discard)
    assert w.close() and load_problem(problem).t_final == 20.0


# -- a result the window cannot show (issue 9): said in the window, nothing drawn -------------------


@pytest.fixture(scope="module")
def solved(fmu_dir, tmp_path_factory) -> dict:
    from fatigue_opt.api import solve_and_certify
    from fatigue_opt.progress import Monitor

    _, data = solve_and_certify(load_problem(paths.PROBLEMS / "j1.toml"), fmu_dir, Monitor(report=lambda _: None))
    return json.loads(json.dumps(data))


def broken(solved: dict, tmp_path: Path, edit) -> Path:
    data = json.loads(json.dumps(solved))
    edit(data)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("case, edit, expected", [
    ("trajectory column", lambda d: d["trajectory"].pop("MA"), "trajectory has no column MA"),
    ("metrics", lambda d: d.pop("metrics"), "metrics is missing"),
    ("certificate conditions", lambda d: d["certificate"].pop("conditions"), "certificate.conditions"),
    ("certificate verdict", lambda d: d["certificate"].pop("verdict"), "certificate.verdict"),
])
def test_a_result_missing_what_the_window_shows_is_refused_in_the_window(qtbot, window, solved, tmp_path, case,
                                                                         edit, expected):
    path = broken(solved, tmp_path, edit)
    assert not window.open_result(path)
    assert window.last_error.isVisible() and str(path) in window.last_error.text()
    assert expected in window.last_error.text() and expected in window.status.text()
    assert window.run_list.count() == 0 and window.current is None
    assert window.strategy_canvas.figure.axes == [] and window.metrics.rowCount() == 0
    assert window.verdict.text() == "no certificate yet"


def test_a_result_without_a_certificate_says_so_instead_of_a_verdict(qtbot, window, solved, tmp_path):
    path = broken(solved, tmp_path, lambda d: d.pop("certificate"))
    assert window.open_result(path)
    assert "no certificate in this result" in window.verdict.text() and "HOLD" not in window.verdict.text()
    assert window.conditions.rowCount() == 0
    assert window.metric_values()["objective J"] == f"{solved['objective']:.8g}"


# -- layout: nothing clipped at 1280x800 (and at QT_SCALE_FACTOR=2 under Xvfb), plots follow ---------


def clipped_widgets(window) -> list[str]:
    """Visible labels, buttons, boxes and fields narrower or lower than they need to be."""
    found = []
    for kind in (QLabel, QAbstractButton, QCheckBox, QComboBox, QLineEdit, QPushButton):
        for widget in window.findChildren(kind):
            if not widget.isVisibleTo(window) or widget.window() is not window:
                continue
            need = widget.minimumSizeHint()
            if isinstance(widget, QLabel) and widget.wordWrap():
                short = widget.height() < widget.heightForWidth(widget.width())
            else:
                short = widget.width() < need.width() or widget.height() < need.height()
            if short:
                found.append(f"{type(widget).__name__} {widget.objectName() or widget.text()[:30]!r}: "
                             f"{widget.width()}x{widget.height()} < {need.width()}x{need.height()}")
    return found


def plot_overflow(canvas) -> list[str]:
    """Axes whose ticks, labels or title reach outside the figure."""
    figure = canvas.figure
    canvas.draw()
    renderer = canvas.get_renderer()
    box = figure.bbox
    out = []
    for k, ax in enumerate(figure.axes):
        tight = ax.get_tightbbox(renderer)
        if tight.x0 < box.x0 - 1 or tight.y0 < box.y0 - 1 or tight.x1 > box.x1 + 1 or tight.y1 > box.y1 + 1:
            out.append(f"axes {k} {ax.get_ylabel()!r}: {tight} outside {box}")
    return out


@pytest.mark.parametrize("seed", ["j2_2mf.toml", "bakir_times.toml"])
def test_layout_at_1280x800_nothing_clipped_and_the_plots_follow_the_window(qtbot, window, seed):
    window.open_problem(paths.PROBLEMS / seed)
    data = run_and_wait(qtbot, window)
    window.resize(1280, 800)
    qtbot.waitUntil(lambda: window.width() == 1280 and window.height() == 800)
    assert window.minimumSizeHint().width() <= 1280 and window.minimumSizeHint().height() <= 800
    qtbot.wait(100)
    assert clipped_widgets(window) == []
    for tab in range(window.tabs.count()):
        window.tabs.setCurrentIndex(tab)
        qtbot.wait(50)
        assert clipped_widgets(window) == [], window.tabs.tabText(tab)
    window.tabs.setCurrentIndex(0)
    canvas = window.strategy_canvas
    ratio = canvas.devicePixelRatioF()
    for size in ((1280, 800), (1000, 700), (1600, 1000)):
        window.resize(*size)
        qtbot.wait(100)
        width, height = canvas.figure.get_size_inches() * canvas.figure.dpi
        assert abs(width - canvas.width() * ratio) <= 2 and abs(height - canvas.height() * ratio) <= 2
        assert plot_overflow(canvas) == [], size
    assert data["status"] in ("converged", "cancelled")


def test_colours_are_readable_on_a_dark_palette(qtbot, window):
    app = QApplication.instance()
    light = app.palette()
    dark = QPalette()
    for role, color in ((QPalette.ColorRole.Window, "#2b2b2b"), (QPalette.ColorRole.WindowText, "#e6e6e6"),
                        (QPalette.ColorRole.Base, "#1e1e1e"), (QPalette.ColorRole.Text, "#e6e6e6"),
                        (QPalette.ColorRole.Button, "#3a3a3a"), (QPalette.ColorRole.ButtonText, "#e6e6e6")):
        dark.setColor(role, QColor(color))
    app.setPalette(dark)
    try:
        background = dark.color(QPalette.ColorRole.Window)
        for kind in ("ok", "error"):
            assert contrast(QColor(text_color(kind)), background) >= 4.5, kind
        window.open_problem(paths.PROBLEMS / "j1.toml")
        type_into(qtbot, window.form.edit("control.intervals"), "many")
        shown = window.form.status.styleSheet().split("color: ")[1]
        assert contrast(QColor(shown), background) >= 4.5
        background_field, text_field = (part.split(": ")[1] for part in INVALID_FIELD.split("; "))
        assert window.form.edit("control.intervals").styleSheet() == INVALID_FIELD
        assert contrast(QColor(background_field), QColor(text_field)) >= 4.5
        for kind in ("ok", "error"):  # the verdict banner: white on its own colour
            assert contrast(QColor("white"), QColor(LIGHT[kind])) >= 4.5
    finally:
        app.setPalette(light)
