"""The main window: problem form, run controls, plots, metrics, certificate and comparison."""
from __future__ import annotations

import gc
import math
import os
from pathlib import Path

os.environ.setdefault("QT_API", "pyside6")

from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PySide6 import __version__ as pyside_version  # noqa: E402
from PySide6.QtCore import QElapsedTimer, QEventLoop, Qt, QTimer, Signal, qVersion  # noqa: E402
from PySide6.QtGui import QAction, QColor, QKeySequence  # noqa: E402
from PySide6.QtWidgets import (QApplication, QFileDialog, QHBoxLayout, QHeaderView, QLabel, QListWidget,  # noqa: E402
                               QListWidgetItem, QMainWindow, QMessageBox, QProgressBar, QPushButton, QScrollArea,
                               QSplitter, QTableWidget, QTableWidgetItem, QTabWidget, QVBoxLayout, QWidget)

from fatigue_opt import paths  # noqa: E402
from fatigue_opt.certify.trust import UNCHECKED, checked  # noqa: E402
from fatigue_opt.fmu_driver import sha256  # noqa: E402
from fatigue_opt.report.plotting import draw_history, draw_strategy  # noqa: E402
from fatigue_opt.kinds import kind_of  # noqa: E402
from fatigue_opt.problems import ProblemError, load_problem, models, save_problem  # noqa: E402
from fatigue_opt.results import ResultError, load_result, versions, write_result  # noqa: E402

from fatigue_opt.gui import settings
from fatigue_opt.gui.problem_form import ProblemForm  # noqa: E402
from fatigue_opt.gui.result_check import check_displayable  # noqa: E402
from fatigue_opt.gui.solve_worker import SolveWorker, start  # noqa: E402
from fatigue_opt.gui.theme import LIGHT, text_color  # noqa: E402

TITLE = "fatigue-opt — optimal strategies of muscle force under fatigue"
OPENED_BY_SUFFIX = {".toml": "problem", ".json": "result"}
# While a solve runs the convergence plot is drawn this long after an iteration it does not show
# yet: at most that often (a draw takes about 30 ms of this thread, with the GIL, and a
# multi-start reports hundreds of iterations a second), and never much later
HISTORY_REDRAW_MS = 250


class PlotCanvas(FigureCanvasQTAgg):
    """A figure that follows the widget's size: laid out again at every resize."""

    def __init__(self, height: float = 5.0):
        super().__init__(Figure(figsize=(7.0, height), dpi=100))
        self.setMinimumSize(320, 240)

    def resizeEvent(self, event):
        super().resizeEvent(event)  # the figure takes the new size...
        if self.figure.axes:  # ... and its layout follows (fatigue_opt.report.plotting laid it out once)
            self.figure.tight_layout()

    def draw(self):
        super().draw()
        if self._shrink_wide_titles():  # laid out again with the smaller titles
            self.figure.tight_layout()
            super().draw()

    def _shrink_wide_titles(self) -> bool:
        """A title wider than its axes gets a smaller font: the tight layout would give a long
        title the room it needs and push the axes' labels out of the figure."""
        renderer = self.get_renderer()
        changed = False
        for ax in self.figure.axes:
            title = ax.title.get_window_extent(renderer)
            if title.width > ax.bbox.width + 1:
                ax.title.set_fontsize(max(5.0, ax.title.get_fontsize() * 0.95 * ax.bbox.width / title.width))
                changed = True
        return changed


class MainWindow(QMainWindow):
    run_finished = Signal(dict)  # the result data of a finished solve
    run_failed = Signal(str)

    def __init__(self, fmu_dir: Path | None = None):
        super().__init__()
        self.setWindowTitle(f"{TITLE}[*]")
        self.fmu_dir = fmu_dir
        self.runs: list[tuple[dict, dict | None]] = []  # (result data, baseline data)
        self.current: int | None = None
        self.history: list[float] = []
        self.worker: SolveWorker | None = None
        self.thread = None
        self.last_error: QMessageBox | None = None
        self.dialog: QMessageBox | QFileDialog | None = None  # the last dialog opened (scripts and tests)
        self.problem_path: Path | None = None  # where Save writes the problem
        self.solve_clock = QElapsedTimer()
        self.history_timer = QTimer(self)  # the next draw of the convergence plot
        self.history_timer.setSingleShot(True)
        self.history_timer.setInterval(HISTORY_REDRAW_MS)
        self.history_timer.timeout.connect(self._draw_history)
        self.clock_timer = QTimer(self)
        self.clock_timer.setInterval(200)
        self.clock_timer.timeout.connect(self._show_solve_time)
        self.setAcceptDrops(True)
        self.form_valid = False
        self._build()
        self._menus()
        self._restore_layout()
        self._update_run_actions()

    # -- layout -----------------------------------------------------------------------------

    def _build(self):
        self.form = ProblemForm()
        self.run_button = QPushButton("Run")
        self.run_button.setObjectName("run")
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setObjectName("cancel")
        self.cancel_button.setEnabled(False)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1)
        self.progress.setFormat("idle")
        self.status = QLabel("Load a seed problem (menu Seeds) or edit the form, then Run.")
        self.status.setWordWrap(True)
        self.run_list = QListWidget()
        self.run_list.setObjectName("runs")
        self.run_list.setMinimumHeight(80)
        self.run_list.setWordWrap(True)  # a long problem name wraps instead of running off the edge
        buttons = QHBoxLayout()
        buttons.addWidget(self.run_button)
        buttons.addWidget(self.cancel_button)
        left = QWidget()
        left_layout = QVBoxLayout(left)
        left_layout.addWidget(self.form)
        left_layout.addLayout(buttons)
        left_layout.addWidget(self.progress)
        left_layout.addWidget(self.status)
        left_layout.addWidget(QLabel("Solved runs (kept; tick to compare):"))
        left_layout.addWidget(self.run_list, 1)
        # the form scrolls rather than being squeezed on a small screen or at a large scale
        self.left_panel = QScrollArea()
        self.left_panel.setObjectName("left")
        self.left_panel.setWidget(left)
        self.left_panel.setWidgetResizable(True)
        self.left_panel.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.left_panel.setMinimumWidth(left.minimumSizeHint().width() + 24)

        self.strategy_canvas = PlotCanvas(6.0)
        self.history_canvas = PlotCanvas(3.0)
        self.metrics = QTableWidget()
        self.metrics.setObjectName("metrics")
        self.verdict = QLabel("no certificate yet")
        self.verdict.setObjectName("verdict")
        self.verdict.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.verdict.setWordWrap(True)
        self.conditions = QTableWidget()
        self.compare_canvas = PlotCanvas(6.0)
        self.compare_table = QTableWidget()

        strategy = QWidget()
        strategy_layout = QVBoxLayout(strategy)
        strategy_layout.addWidget(self.verdict)
        strategy_layout.addWidget(self.strategy_canvas, 5)
        strategy_layout.addWidget(self.metrics, 2)
        certificate = QWidget()
        certificate_layout = QVBoxLayout(certificate)
        certificate_layout.addWidget(self.conditions)
        compare = QWidget()
        compare_layout = QVBoxLayout(compare)
        compare_layout.addWidget(self.compare_canvas, 3)
        compare_layout.addWidget(self.compare_table, 1)
        self.tabs = QTabWidget()
        self.tabs.addTab(strategy, "Strategy")
        self.tabs.addTab(self.history_canvas, "Convergence")
        self.tabs.addTab(certificate, "Certificate")
        self.tabs.addTab(compare, "Compare")

        self.splitter = QSplitter()
        self.splitter.setObjectName("splitter")
        self.splitter.addWidget(self.left_panel)
        self.splitter.addWidget(self.tabs)
        self.splitter.setStretchFactor(1, 3)
        self.splitter.setChildrenCollapsible(False)
        self.setCentralWidget(self.splitter)

        self.iteration_label = QLabel("iteration –")
        self.iteration_label.setObjectName("iteration")
        self.time_label = QLabel("solve time –")
        self.time_label.setObjectName("solve_time")
        self.statusBar().addPermanentWidget(self.iteration_label)
        self.statusBar().addPermanentWidget(self.time_label)

        self.run_button.clicked.connect(self.start_run)
        self.cancel_button.clicked.connect(self.cancel_run)
        self.form.validity_changed.connect(self._on_validity)
        self.form.edited.connect(lambda: self.setWindowModified(True))
        self.run_list.currentRowChanged.connect(self.show_run)
        self.run_list.itemChanged.connect(lambda _: self.update_comparison())

    def _menus(self):
        self.actions: dict[str, QAction] = {}

        def action(menu, key: str, text: str, slot, shortcut=None) -> QAction:
            item = QAction(text, self)
            if shortcut is not None:
                item.setShortcut(QKeySequence(shortcut))
            item.triggered.connect(lambda checked=False: slot())  # not the checked flag as an argument
            menu.addAction(item)
            self.actions[key] = item
            return item

        file_menu = self.menuBar().addMenu("&File")
        action(file_menu, "open_problem", "&Open problem…", self._open_problem_dialog, QKeySequence.StandardKey.Open)
        action(file_menu, "open_result", "Open &result…", self._open_result_dialog, "Ctrl+Shift+O")
        action(file_menu, "open_study", "Open s&tudy directory…", self._open_study_dialog)
        action(file_menu, "open_session", "Open se&ssion directory…", self._open_session_dialog)
        self.recent_menu = file_menu.addMenu("Open r&ecent")
        self.recent_menu.aboutToShow.connect(self._fill_recent_menu)
        file_menu.addSeparator()
        action(file_menu, "save_problem", "&Save problem", self._save_problem, QKeySequence.StandardKey.Save)
        action(file_menu, "save_problem_as", "Save problem &as…", self._save_problem_dialog, "Ctrl+Shift+S")
        action(file_menu, "save_result", "Save res&ult…", self._save_result_dialog)
        action(file_menu, "export", "&Export PDF report…", self._export_dialog, "Ctrl+E")
        file_menu.addSeparator()
        action(file_menu, "quit", "&Quit", self.close, "Ctrl+Q")
        run_menu = self.menuBar().addMenu("&Run")
        action(run_menu, "run", "&Run", self.start_run, "Ctrl+R")
        action(run_menu, "cancel", "&Cancel", self.cancel_run, Qt.Key.Key_Escape).setEnabled(False)
        self.seed_menu = self.menuBar().addMenu("&Seeds")
        for path in sorted(paths.PROBLEMS.glob("*.toml")):
            problem = load_problem(path)
            item = QAction(f"{problem.name} — {problem.title or path.stem}", self)
            item.triggered.connect(lambda checked=False, p=path: self.open_problem(p))
            self.seed_menu.addAction(item)
        help_menu = self.menuBar().addMenu("&Help")
        action(help_menu, "about", "&About fatigue-opt", self.show_about)
        self._fill_recent_menu()

    def _on_validity(self, ok: bool, _message: str):
        self.form_valid = ok
        if hasattr(self, "actions"):
            self._update_run_actions()

    def _update_run_actions(self):
        idle = self.worker is None
        self.run_button.setEnabled(idle and self.form_valid)
        self.actions["run"].setEnabled(idle and self.form_valid)
        self.cancel_button.setEnabled(not idle)
        self.actions["cancel"].setEnabled(not idle)

    # -- remembered between sessions ----------------------------------------------------------

    def _restore_layout(self):
        store = settings.store()
        geometry, state, split = store.value("geometry"), store.value("state"), store.value("splitter")
        if geometry is None or not self.restoreGeometry(geometry):
            screen = self.screen().availableGeometry()
            self.resize(min(1400, int(0.95 * screen.width())), min(900, int(0.92 * screen.height())))
        if state is not None:
            self.restoreState(state)
        if split is None or not self.splitter.restoreState(split):
            left = max(self.left_panel.minimumWidth(), int(0.32 * self.width()))
            self.splitter.setSizes([left, self.width() - left])

    def _save_layout(self):
        store = settings.store()
        store.setValue("geometry", self.saveGeometry())
        store.setValue("state", self.saveState())
        store.setValue("splitter", self.splitter.saveState())

    def _fill_recent_menu(self):
        self.recent_menu.clear()
        for path in settings.recent_files():
            item = self.recent_menu.addAction(str(path))
            item.triggered.connect(lambda checked=False, p=path: self.open_file(p))
        self.recent_menu.setEnabled(bool(self.recent_menu.actions()))

    # -- errors and dialogs -------------------------------------------------------------------

    def show_error(self, title: str, message: str):
        """A dialog with the message; non-blocking, so that scripts and tests can read and close it."""
        box = QMessageBox(QMessageBox.Icon.Critical, title, message, QMessageBox.StandardButton.Ok, self)
        box.setObjectName("error")
        box.open()
        self.last_error = box
        self.status.setText(f"{title}: {message}")

    def show_about(self):
        found = {"fatigue-opt": "", **versions(), "PySide6": pyside_version, "Qt": qVersion()}
        lines = [f"{name} {version}" for name, version in found.items() if version]
        for model in models():
            fmu = paths.fmu_path(model, self.fmu_dir)
            lines.append(f"{model}.fmu SHA-256: {sha256(fmu) if fmu.is_file() else 'not built yet'}")
        box = QMessageBox(QMessageBox.Icon.Information, "About fatigue-opt",
                          "fatigue-opt — optimal strategies of muscle force under fatigue", QMessageBox.StandardButton.Ok,
                          self)
        box.setObjectName("about")
        box.setInformativeText("\n".join(lines))
        box.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        box.open()
        self.dialog = box

    def _ask_path(self, title: str, name_filter: str, on_chosen, save: bool = False, directory: bool = False,
                  suggested: str = ""):
        """Qt's own file dialog, window-modal and non-blocking: `on_chosen(path)` when accepted."""
        dialog = QFileDialog(self, title, str(settings.last_directory(paths.PROBLEMS if not save else Path.cwd())))
        dialog.setOption(QFileDialog.Option.DontUseNativeDialog)
        dialog.setObjectName("file_dialog")
        if directory:
            dialog.setFileMode(QFileDialog.FileMode.Directory)
            dialog.setOption(QFileDialog.Option.ShowDirsOnly)
        elif save:
            dialog.setAcceptMode(QFileDialog.AcceptMode.AcceptSave)
            dialog.setDefaultSuffix(name_filter.rsplit("*.", 1)[-1].rstrip(")"))
            dialog.selectFile(suggested)
        else:
            dialog.setFileMode(QFileDialog.FileMode.ExistingFile)
        if name_filter:
            dialog.setNameFilter(name_filter)
        dialog.fileSelected.connect(lambda path: on_chosen(Path(path)) if path else None)
        dialog.open()
        self.dialog = dialog

    # -- files ------------------------------------------------------------------------------

    def open_file(self, path) -> bool:
        """A problem (.toml) or a result (.json), by its suffix: the recent files and drops."""
        path = Path(path)
        kind = OPENED_BY_SUFFIX.get(path.suffix.lower())
        if kind is None:
            self.show_error("Cannot open the file", f"{path}: expected a problem (.toml) or a result (.json)")
            return False
        if not path.is_file():
            settings.forget_file(path)
            self.show_error("Cannot open the file", f"{path}: no such file")
            return False
        return self.open_problem(path) if kind == "problem" else self.open_result(path)

    def open_problem(self, path) -> bool:
        try:
            self.form.set_problem(load_problem(path))
        except ProblemError as exc:
            self.show_error("Cannot open the problem", str(exc))
            return False
        path = Path(path)
        if path.resolve().parent != paths.PROBLEMS.resolve():  # a seed is not overwritten by Save
            settings.remember_file(path)
            self.problem_path = path
        else:
            self.problem_path = None
        self.setWindowModified(False)
        self.status.setText(f"problem {path}")
        return True

    def save_problem(self, path) -> bool:
        try:
            save_problem(self.form.problem(), path)
        except (ProblemError, OSError) as exc:
            self.show_error("Cannot save the problem", str(exc))
            return False
        self.problem_path = Path(path)
        settings.remember_file(self.problem_path)
        self.setWindowModified(False)
        self.status.setText(f"saved {path}")
        return True

    def open_result(self, path) -> bool:
        try:
            data = load_result(path)
            check_displayable(data, str(path))
        except ResultError as exc:
            self.show_error("Cannot open the result", str(exc))
            return False
        self._progress(f"re-checking the certificate of {path} …")
        data = checked(data, self.fmu_dir, str(path))  # the stored certificate is only a claim
        settings.remember_file(Path(path))
        self.add_run(data, None)
        self.status.setText(f"result {path}")
        return True

    def save_result(self, directory) -> bool:
        if self.current is None:
            self.show_error("Nothing to save", "solve a problem first")
            return False
        try:
            write_result(self.runs[self.current][0], Path(directory))
        except OSError as exc:
            self.show_error("Cannot save the result", f"{directory}: {exc.strerror or exc}")
            return False
        settings.remember_directory(Path(directory))
        self.status.setText(f"result saved into {directory}")
        return True

    def export_report(self, path) -> bool:
        if self.current is None:
            self.show_error("Nothing to report", "solve a problem or open a result first")
            return False
        from fatigue_opt.report.pdf import write_problem_report

        data, baseline = self.runs[self.current]
        try:
            write_problem_report(data, Path(path), baseline, command="fatigue-opt gui (export)", fmu_dir=self.fmu_dir)
        except Exception as exc:  # the earlier report stays: the writer renames only on success
            self.show_error("Cannot write the report", f"{type(exc).__name__}: {exc}")
            return False
        settings.remember_directory(Path(path).parent)
        self.status.setText(f"report written to {path}")
        return True

    def _open_problem_dialog(self):
        self._ask_path("Open problem", "Problem files (*.toml)", self.open_problem)

    def _save_problem(self):
        if self.problem_path is None:
            self._save_problem_dialog()
        else:
            self.save_problem(self.problem_path)

    def _save_problem_dialog(self, then=None):
        def chosen(path):
            if self.save_problem(path) and then is not None:
                then()

        self._ask_path("Save problem", "Problem files (*.toml)", chosen, save=True,
                       suggested=f"{self.form.edit('meta.name').text() or 'problem'}.toml")

    def _open_result_dialog(self):
        self._ask_path("Open result", "Result files (*.json)", self.open_result)

    def _save_result_dialog(self):
        self._ask_path("Save result into", "", self.save_result, directory=True)

    def _open_study_dialog(self):
        self._ask_path("Open study directory (fatigue-opt sweep --out)", "", self.open_study, directory=True)

    def open_study(self, directory):
        """A study's views in a window of their own (gui/study_view.py); a click opens a point."""
        from fatigue_opt.gui.study_view import StudyView

        return self._show_view(lambda: StudyView(directory, self.open_result, self.fmu_dir, self._progress),
                               "Cannot open the study")

    def _progress(self, line: str):
        """A line of long work done here (re-checking certificates), drawn at once: the window
        repaints, and takes no input until the work ends."""
        self.status.setText(line)
        QApplication.processEvents(QEventLoop.ProcessEventsFlag.ExcludeUserInputEvents)

    def _open_session_dialog(self):
        self._ask_path("Open session directory (fatigue-opt session --out)", "", self.open_session, directory=True)

    def open_session(self, directory):
        """A session's figures and strategies in a window of their own (gui/session_view.py)."""
        from fatigue_opt.gui.session_view import SessionView

        return self._show_view(lambda: SessionView(directory), "Cannot open the session")

    def _show_view(self, make, failure: str):
        """A window of its own made by make(), kept alive with this one; None (and the error
        shown) when its directory cannot be read."""
        try:
            view = make()
        except ResultError as exc:
            self.show_error(failure, str(exc))
            return None
        self.views = [*getattr(self, "views", []), view]
        view.show()
        return view

    def _export_dialog(self):
        name = self.runs[self.current][0]["problem"]["meta"]["name"] if self.current is not None else "report"
        self._ask_path("Export report", "PDF (*.pdf)", self.export_report, save=True, suggested=f"{name}.pdf")

    def dragEnterEvent(self, event):
        if self._dropped_file(event.mimeData()) is not None:
            event.acceptProposedAction()
        else:
            event.ignore()

    def dropEvent(self, event):
        path = self._dropped_file(event.mimeData())
        if path is not None:
            event.acceptProposedAction()
            self.open_file(path)

    @staticmethod
    def _dropped_file(mime) -> Path | None:
        """The one local problem or result file dropped, or None."""
        urls = mime.urls() if mime.hasUrls() else []
        if len(urls) != 1 or not urls[0].isLocalFile():
            return None
        path = Path(urls[0].toLocalFile())
        return path if path.suffix.lower() in OPENED_BY_SUFFIX else None

    # -- running ----------------------------------------------------------------------------

    def start_run(self):
        if self.worker is not None:
            return
        try:
            problem = self.form.problem()
        except ProblemError as exc:
            self.show_error("The problem is not valid", str(exc))
            return
        self.history = []
        self._draw_history()
        self.worker = SolveWorker(problem, self.fmu_dir)
        self.worker.progress.connect(self._on_progress)
        self.worker.message.connect(self.status.setText)
        self.worker.finished.connect(self._on_finished)
        self.worker.failed.connect(self._on_failed)
        # Qt objects must be destroyed in their own thread: collect cyclic garbage here, in the
        # GUI thread, and not at all while the worker runs (a collection in the worker thread
        # would destroy dead widgets there and crash)
        gc.collect()
        gc.disable()
        self.thread = start(self.worker)
        self._update_run_actions()
        self.solve_clock.start()
        self.clock_timer.start()
        self.iteration_label.setText("iteration 0")
        self._show_solve_time()
        self.progress.setRange(0, 0)  # busy: the number of iterations is not known in advance
        self.progress.setFormat("solving")

    def cancel_run(self):
        if self.worker is not None:
            self.worker.cancel()
            self.status.setText("cancelling: the solver stops at its next iteration and keeps the best point")

    def _show_solve_time(self, seconds: float | None = None):
        seconds = self.solve_clock.elapsed() / 1000 if seconds is None else seconds
        self.time_label.setText(f"solve time {seconds:.2f} s")

    def _on_progress(self, iteration: int, objective: float):
        self.history.append(objective)
        self.iteration_label.setText(f"iteration {iteration}")
        self.status.setText(f"iteration {iteration}, objective J = {objective:.10g}")
        if not self.history_timer.isActive():
            self.history_timer.start()

    def _draw_history(self):
        draw_history(self.history_canvas.figure, self.history)
        self.history_canvas.draw_idle()

    def _finish_run(self):
        if self.thread is not None:  # the worker has returned: its thread only has to leave its loop
            self.thread.quit()
            self.thread.wait()
        self.worker, self.thread = None, None
        gc.enable()
        gc.collect()
        self.clock_timer.stop()
        self.history_timer.stop()  # the result's history is drawn with the run, a failed run's below
        self._show_solve_time()
        self._update_run_actions()
        self.progress.setRange(0, 1)
        self.progress.setValue(1)

    def _on_finished(self, data: dict, baseline):
        self._finish_run()
        self.progress.setFormat(data["status"])
        self.add_run(data, baseline)
        self.status.setText(f"{data['problem']['meta']['name']}: {data['status']}, J = {data['objective']:.10g}; "
                            f"necessary conditions: {data.get('certificate', {}).get('verdict', 'not checked')}")
        self.run_finished.emit(data)

    def _on_failed(self, message: str):
        self._finish_run()
        self._draw_history()  # the iterations the failed run reached
        self.progress.setFormat("failed")
        self.show_error("The solve failed", message)
        self.run_failed.emit(message)

    # -- showing ----------------------------------------------------------------------------

    def add_run(self, data: dict, baseline: dict | None):
        self.runs.append((data, baseline))
        item = QListWidgetItem(f"{data['problem']['meta']['name']} — J = {data['objective']:.8g} ({data['status']})")
        item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
        item.setToolTip(item.text())
        item.setCheckState(Qt.CheckState.Unchecked)
        self.run_list.addItem(item)
        self.run_list.setCurrentRow(len(self.runs) - 1)

    def show_run(self, row: int):
        if row < 0 or row >= len(self.runs):
            return
        self.current = row
        data, baseline = self.runs[row]
        draw_strategy(self.strategy_canvas.figure, data, baseline)
        self.strategy_canvas.draw_idle()
        draw_history(self.history_canvas.figure, data.get("history", []))
        self.history_canvas.draw_idle()
        self._fill_metrics(data, baseline)
        self._fill_certificate(data)
        self.update_comparison()
        solver = data["solver"]
        if isinstance(solver.get("iterations"), int):
            self.iteration_label.setText(f"iteration {solver['iterations']}")
        if isinstance(solver.get("wall_time"), (int, float)) and math.isfinite(solver["wall_time"]):
            self._show_solve_time(solver["wall_time"])

    def _fill_metrics(self, data: dict, baseline: dict | None):
        rows = [("objective J", data["objective"], baseline["objective"] if baseline else None, "")]
        rows += kind_of(data["model"]).table_rows(data, baseline)
        table = self.metrics
        table.clear()
        table.setColumnCount(4)
        table.setHorizontalHeaderLabels(["quantity", "this run", "baseline", "unit"])
        table.setRowCount(len(rows))
        for r, (label, value, base, unit) in enumerate(rows):
            for c, text in enumerate((label, _fmt(value), _fmt(base), unit)):
                table.setItem(r, c, QTableWidgetItem(text))
        table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        table.verticalHeader().setVisible(False)

    def metric_values(self) -> dict[str, str]:
        """What the metrics table shows, by quantity (for scripts and tests)."""
        return {self.metrics.item(r, 0).text(): self.metrics.item(r, 1).text() for r in range(self.metrics.rowCount())}

    def _fill_certificate(self, data: dict):
        certificate = data.get("certificate")
        if not certificate or certificate["verdict"] == UNCHECKED:
            name = data["problem"]["meta"]["name"]
            self.verdict.setText(f"{name}: no certificate in this result — the necessary conditions are not checked "
                                 f"(fatigue-opt check computes them)" if not certificate else
                                 f"{name}: the certificate stored in this result (verdict "
                                 f"{certificate['stored_verdict']}) could not be re-checked, so it does not hold "
                                 f"here: {certificate['reason']}")
            self.verdict.setStyleSheet(f"font-weight: bold; color: {text_color('error')}")
            self.conditions.clear()
            self.conditions.setRowCount(0)
            self.conditions.setColumnCount(0)
            return
        holds = certificate["verdict"] == "holds"
        self.verdict.setText(f"{data['problem']['meta']['name']}: necessary conditions "
                             f"{'HOLD' if holds else 'FAIL'} — {data['status']}")
        self.verdict.setStyleSheet(f"font-size: 15pt; font-weight: bold; color: white; padding: 6px; "
                                   f"background: {LIGHT['ok' if holds else 'error']}")
        rows = certificate["conditions"]
        self.conditions.clear()
        self.conditions.setColumnCount(5)
        self.conditions.setHorizontalHeaderLabels(["condition", "residual", "tolerance", "verdict", "meaning"])
        self.conditions.setRowCount(len(rows))
        for r, c in enumerate(rows):
            values = (c["name"], f"{c['residual']:.3e}", "–" if c["verdict"] == "info" else f"{c['tolerance']:.1e}",
                      c["verdict"], c["description"])
            for k, text in enumerate(values):
                item = QTableWidgetItem(text)
                if k == 3 and c["verdict"] == "fails":
                    item.setForeground(QColor(text_color("error")))
                self.conditions.setItem(r, k, item)
        self.conditions.resizeColumnsToContents()
        self.conditions.horizontalHeader().setStretchLastSection(True)

    def compared(self) -> list[dict]:
        """The current run and the ticked runs of the same model."""
        if self.current is None:
            return []
        model = self.runs[self.current][0]["model"]
        chosen = [self.runs[self.current][0]]
        for r in range(self.run_list.count()):
            data = self.runs[r][0]
            if r != self.current and self.run_list.item(r).checkState() == Qt.CheckState.Checked and \
                    data["model"] == model:
                chosen.append(data)
        return chosen

    def update_comparison(self):
        runs = self.compared()
        if not runs:
            return
        draw_strategy(self.compare_canvas.figure, runs[0], None, tuple(runs[1:]))
        self.compare_canvas.draw_idle()
        kind = kind_of(runs[0]["model"])
        columns = ["run", "J", "status", "conditions"] + [header for header, _ in kind.compare_columns(runs[0])]
        table = self.compare_table
        table.clear()
        table.setColumnCount(len(columns))
        table.setHorizontalHeaderLabels(columns)
        table.setRowCount(len(runs))
        for r, data in enumerate(runs):
            extra = [value for _, value in kind.compare_columns(data)]
            values = [data["problem"]["meta"]["name"], _fmt(data["objective"]), data["status"],
                      data.get("certificate", {}).get("verdict", "-")] + [_fmt(v) for v in extra]
            for c, text in enumerate(values):
                table.setItem(r, c, QTableWidgetItem(text))
        table.resizeColumnsToContents()

    def closeEvent(self, event):
        if self.isWindowModified() and not self._may_discard_changes():
            event.ignore()
            return
        if self.worker is not None:  # stop the solve; its thread ends when the solver returns
            self.worker.cancel()
            if self.thread is not None:
                self.thread.quit()
                self.thread.wait()
            self.worker, self.thread = None, None
            gc.enable()
        self._save_layout()
        super().closeEvent(event)

    def _may_discard_changes(self) -> bool:
        """Ask what becomes of the edited problem; True when the window may close now."""
        buttons = QMessageBox.StandardButton
        box = QMessageBox(QMessageBox.Icon.Warning, "Unsaved changes", "The problem in the form has unsaved changes.",
                          buttons.Save | buttons.Discard | buttons.Cancel, self)
        box.setObjectName("unsaved")
        box.setInformativeText("Save them before closing?")
        box.setDefaultButton(buttons.Save)
        self.dialog = box
        answer = box.exec()
        if answer == buttons.Discard:
            return True
        if answer == buttons.Save:
            if self.problem_path is not None:
                return self.save_problem(self.problem_path)
            self._save_problem_dialog(then=self.close)  # closes once saved
        return False


def _fmt(value) -> str:
    if value is None:
        return "–"
    return f"{value:.8g}"

