"""The main window: problem form, run controls, plots, metrics, certificate and comparison."""
from __future__ import annotations

import gc
import os
from pathlib import Path

os.environ.setdefault("QT_API", "pyside6")

from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PySide6.QtCore import Qt, Signal  # noqa: E402
from PySide6.QtGui import QAction, QColor  # noqa: E402
from PySide6.QtWidgets import (QFileDialog, QHBoxLayout, QHeaderView, QLabel, QListWidget, QListWidgetItem,  # noqa: E402
                               QMainWindow, QMessageBox, QProgressBar, QPushButton, QSplitter, QTableWidget,
                               QTableWidgetItem, QTabWidget, QVBoxLayout, QWidget)

from tools import paths  # noqa: E402
from tools.plotting import draw_history, draw_strategy  # noqa: E402
from tools.problems import ProblemError, load_problem, save_problem  # noqa: E402
from tools.published import METRIC_KEYS  # noqa: E402
from tools.results import ResultError, load_result, write_result  # noqa: E402

from .problem_form import ProblemForm  # noqa: E402
from .solve_worker import SolveWorker, start  # noqa: E402

METRIC_NAMES = {"a": ("a = ∫MA dt", "%·s"), "b": ("b = ∫MF dt", "%·s"), "c": ("c = ∫B dt", "1"),
                "a_over_b": ("a/b", "1"), "a_over_c": ("a/c", "%·s"), "a_over_bc": ("a/(b·c)", "1")}
PULSE_STATES = [("F", "N", 1.0), ("CN", "1", 1.0), ("A", "N/s", 1.0), ("Km", "1", 1.0), ("tau1", "ms", 1000.0)]


class PlotCanvas(FigureCanvasQTAgg):
    def __init__(self, height: float = 5.0):
        super().__init__(Figure(figsize=(7.0, height), dpi=100))


class MainWindow(QMainWindow):
    run_finished = Signal(dict)  # the result data of a finished solve
    run_failed = Signal(str)

    def __init__(self, fmu_dir: Path | None = None):
        super().__init__()
        self.setWindowTitle("fatigue-opt — optimal strategies of muscle force under fatigue")
        self.fmu_dir = fmu_dir
        self.runs: list[tuple[dict, dict | None]] = []  # (result data, baseline data)
        self.current: int | None = None
        self.history: list[float] = []
        self.worker: SolveWorker | None = None
        self.thread = None
        self.last_error: QMessageBox | None = None
        self._build()
        self._menus()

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

        self.strategy_canvas = PlotCanvas(6.0)
        self.history_canvas = PlotCanvas(3.0)
        self.metrics = QTableWidget()
        self.metrics.setObjectName("metrics")
        self.verdict = QLabel("no certificate yet")
        self.verdict.setObjectName("verdict")
        self.verdict.setAlignment(Qt.AlignmentFlag.AlignCenter)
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

        splitter = QSplitter()
        splitter.addWidget(left)
        splitter.addWidget(self.tabs)
        splitter.setStretchFactor(1, 3)
        self.setCentralWidget(splitter)
        self.resize(1400, 900)

        self.run_button.clicked.connect(self.start_run)
        self.cancel_button.clicked.connect(self.cancel_run)
        self.form.validity_changed.connect(lambda ok, _: self.run_button.setEnabled(ok and self.worker is None))
        self.run_list.currentRowChanged.connect(self.show_run)
        self.run_list.itemChanged.connect(lambda _: self.update_comparison())

    def _menus(self):
        file_menu = self.menuBar().addMenu("&File")
        for text, slot, shortcut in (("Open problem…", self._open_problem_dialog, "Ctrl+O"),
                                     ("Save problem…", self._save_problem_dialog, "Ctrl+S"),
                                     ("Open result…", self._open_result_dialog, None),
                                     ("Save result…", self._save_result_dialog, None),
                                     ("Export PDF report…", self._export_dialog, "Ctrl+E"),
                                     ("Quit", self.close, "Ctrl+Q")):
            action = QAction(text, self)
            if shortcut:
                action.setShortcut(shortcut)
            action.triggered.connect(slot)
            file_menu.addAction(action)
        self.seed_menu = self.menuBar().addMenu("&Seeds")
        for path in sorted(paths.PROBLEMS.glob("*.toml")):
            problem = load_problem(path)
            action = QAction(f"{problem.name} — {problem.title or path.stem}", self)
            action.triggered.connect(lambda checked=False, p=path: self.open_problem(p))
            self.seed_menu.addAction(action)

    # -- errors -----------------------------------------------------------------------------

    def show_error(self, title: str, message: str):
        """A dialog with the message; non-blocking, so that scripts and tests can read and close it."""
        box = QMessageBox(QMessageBox.Icon.Critical, title, message, QMessageBox.StandardButton.Ok, self)
        box.setObjectName("error")
        box.open()
        self.last_error = box
        self.status.setText(f"{title}: {message}")

    # -- files ------------------------------------------------------------------------------

    def open_problem(self, path) -> bool:
        try:
            self.form.set_problem(load_problem(path))
        except ProblemError as exc:
            self.show_error("Cannot open the problem", str(exc))
            return False
        self.status.setText(f"problem {path}")
        return True

    def save_problem(self, path) -> bool:
        try:
            save_problem(self.form.problem(), path)
        except (ProblemError, OSError) as exc:
            self.show_error("Cannot save the problem", str(exc))
            return False
        self.status.setText(f"saved {path}")
        return True

    def open_result(self, path) -> bool:
        try:
            data = load_result(path)
        except ResultError as exc:
            self.show_error("Cannot open the result", str(exc))
            return False
        self.add_run(data, None)
        return True

    def save_result(self, directory) -> bool:
        if self.current is None:
            self.show_error("Nothing to save", "solve a problem first")
            return False
        write_result(self.runs[self.current][0], Path(directory))
        return True

    def export_report(self, path) -> bool:
        if self.current is None:
            self.show_error("Nothing to report", "solve a problem or open a result first")
            return False
        from tools.report import write_problem_report

        data, baseline = self.runs[self.current]
        try:
            write_problem_report(data, Path(path), baseline, command="fatigue-opt gui (export)")
        except Exception as exc:  # the earlier report stays: the writer renames only on success
            self.show_error("Cannot write the report", f"{type(exc).__name__}: {exc}")
            return False
        self.status.setText(f"report written to {path}")
        return True

    def _open_problem_dialog(self):
        path, _ = QFileDialog.getOpenFileName(self, "Open problem", str(paths.PROBLEMS), "Problem files (*.toml)")
        if path:
            self.open_problem(path)

    def _save_problem_dialog(self):
        path, _ = QFileDialog.getSaveFileName(self, "Save problem", "problem.toml", "Problem files (*.toml)")
        if path:
            self.save_problem(path)

    def _open_result_dialog(self):
        path, _ = QFileDialog.getOpenFileName(self, "Open result", "", "Result files (*.json)")
        if path:
            self.open_result(path)

    def _save_result_dialog(self):
        directory = QFileDialog.getExistingDirectory(self, "Save result into")
        if directory:
            self.save_result(directory)

    def _export_dialog(self):
        path, _ = QFileDialog.getSaveFileName(self, "Export report", "report.pdf", "PDF (*.pdf)")
        if path:
            self.export_report(path)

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
        draw_history(self.history_canvas.figure, self.history)
        self.history_canvas.draw_idle()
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
        self.run_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self.progress.setRange(0, 0)  # busy: the number of iterations is not known in advance
        self.progress.setFormat("solving")

    def cancel_run(self):
        if self.worker is not None:
            self.worker.cancel()
            self.status.setText("cancelling: the solver stops at its next iteration and keeps the best point")

    def _on_progress(self, iteration: int, objective: float):
        self.history.append(objective)
        self.status.setText(f"iteration {iteration}, objective J = {objective:.10g}")
        if len(self.history) % 5 == 1:
            draw_history(self.history_canvas.figure, self.history)
            self.history_canvas.draw_idle()

    def _finish_run(self):
        if self.thread is not None:  # the worker has returned: its thread only has to leave its loop
            self.thread.quit()
            self.thread.wait()
        self.worker, self.thread = None, None
        gc.enable()
        gc.collect()
        self.cancel_button.setEnabled(False)
        self.run_button.setEnabled(self.form.validate())
        self.progress.setRange(0, 1)
        self.progress.setValue(1)

    def _on_finished(self, data: dict, baseline):
        self._finish_run()
        self.progress.setFormat(data["status"])
        self.add_run(data, baseline)
        self.status.setText(f"{data['problem']['meta']['name']}: {data['status']}, J = {data['objective']:.10g}; "
                            f"necessary conditions: {data['certificate']['verdict']}")
        self.run_finished.emit(data)

    def _on_failed(self, message: str):
        self._finish_run()
        self.progress.setFormat("failed")
        self.show_error("The solve failed", message)
        self.run_failed.emit(message)

    # -- showing ----------------------------------------------------------------------------

    def add_run(self, data: dict, baseline: dict | None):
        self.runs.append((data, baseline))
        item = QListWidgetItem(f"{data['problem']['meta']['name']} — J = {data['objective']:.8g} ({data['status']})")
        item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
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

    def _fill_metrics(self, data: dict, baseline: dict | None):
        rows = [("objective J", data["objective"], baseline["objective"] if baseline else None, "")]
        if data["model"] == "ThreeCompartment":
            for key in METRIC_KEYS:
                label, unit = METRIC_NAMES[key]
                rows.append((label, data["metrics"][key], baseline["metrics"][key] if baseline else None, unit))
        else:
            for name, unit, scale in PULSE_STATES:
                rows.append((f"{name}(T)", scale * data["final_state"][name],
                             scale * baseline["final_state"][name] if baseline else None, unit))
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
        if not certificate:
            self.verdict.setText("necessary conditions not checked")
            self.verdict.setStyleSheet("")
            self.conditions.clear()
            return
        holds = certificate["verdict"] == "holds"
        self.verdict.setText(f"{data['problem']['meta']['name']}: necessary conditions "
                             f"{'HOLD' if holds else 'FAIL'} — {data['status']}")
        self.verdict.setStyleSheet(f"font-size: 15pt; font-weight: bold; color: white; padding: 6px; "
                                   f"background: {'#1a7f37' if holds else '#b42318'}")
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
                    item.setForeground(QColor("#b42318"))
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
        effort = runs[0]["model"] == "ThreeCompartment"
        columns = ["run", "J", "status", "conditions"] + (["a", "b", "c", "a/(b·c)"] if effort else ["F(T) N", "A(T) N/s"])
        table = self.compare_table
        table.clear()
        table.setColumnCount(len(columns))
        table.setHorizontalHeaderLabels(columns)
        table.setRowCount(len(runs))
        for r, data in enumerate(runs):
            extra = ([data["metrics"][k] for k in ("a", "b", "c", "a_over_bc")] if effort
                     else [data["final_state"]["F"], data["final_state"]["A"]])
            values = [data["problem"]["meta"]["name"], _fmt(data["objective"]), data["status"],
                      data.get("certificate", {}).get("verdict", "-")] + [_fmt(v) for v in extra]
            for c, text in enumerate(values):
                table.setItem(r, c, QTableWidgetItem(text))
        table.resizeColumnsToContents()

    def closeEvent(self, event):
        if self.worker is not None:  # stop the solve; its thread ends when the solver returns
            self.worker.cancel()
            if self.thread is not None:
                self.thread.quit()
                self.thread.wait()
            self.worker, self.thread = None, None
            gc.enable()
        super().closeEvent(event)


def _fmt(value) -> str:
    if value is None:
        return "–"
    return f"{value:.8g}"

