"""A study directory (fatigue-opt sweep --out) in the desktop tool: the views of its report
(fatigue_opt.sweep.figures) in tabs, and its table; a click on a point of the front, or a double
click on a row, opens that point's strategy in the main window."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from PySide6.QtWidgets import QTableWidget, QTableWidgetItem, QTabWidget, QVBoxLayout, QWidget

from fatigue_opt.sweep import figures
from fatigue_opt.sweep.directory import StudyDirectory, open_study
from fatigue_opt.sweep.report import family, metric_columns

TABLE_COLUMNS = ("index", "J", "status", "verdict", "time", "worker")


class StudyView(QWidget):
    """One study, in its own window; `open_point(result_path)` shows a point's strategy. Each
    point's certificate is computed again on opening (StudyDirectory.rechecked), against the
    FMUs in `fmu_dir`, with a line per point to `say`."""

    def __init__(self, directory: str | Path, open_point: Callable[[Path], object], fmu_dir: Path | None = None,
                 say: Callable[[str], None] = lambda line: None, parent=None):
        from fatigue_opt.gui.main_window import PlotCanvas  # the canvas that follows its size

        super().__init__(parent)
        self.study: StudyDirectory = open_study(directory).rechecked(fmu_dir, say)
        self.open_point = open_point
        self.setWindowTitle(f"Study {self.study.name} — fatigue-opt")
        self.resize(1000, 720)
        self.front = self.study.front()
        self.certified = figures.certified(self.study.table).reset_index(drop=True)
        self.tabs = QTabWidget(self)
        layout = QVBoxLayout(self)
        layout.addWidget(self.tabs)
        study, table, d = self.study, self.study.table, self.study.description
        log_keys = d.get("log_keys", ())
        self.canvases = {}
        views = []
        if len(study.criteria) >= 2 and not self.certified.empty:
            views.append(("Front", lambda fig: figures.draw_front(fig, table, self.front, study.criteria,
                                                                  study.keys[0])))
            columns = list(dict.fromkeys([c for c, _ in study.criteria] + ["J"]))
            views.append(("Pairs", lambda fig: figures.draw_pairs(fig, table, self.front, columns)))
        views.append(("Against varied", lambda fig: figures.draw_versus(fig, table, study.keys,
                                                                        metric_columns(study)[:5], log_keys)))
        results, position, first = family(study, self.front)
        if results:
            views.append(("Strategies", lambda fig: figures.draw_family(fig, results, position,
                                                                       f"{first}: position on the front")))
        views.append(("Spread", lambda fig: figures.draw_spread(fig, table, metric_columns(study)[:3], study.keys,
                                                                log_keys)))
        for name, draw in views:
            canvas = PlotCanvas()
            draw(canvas.figure)
            canvas.draw()
            self.canvases[name] = canvas
            self.tabs.addTab(canvas, name)
        if "Front" in self.canvases:
            self.canvases["Front"].mpl_connect("pick_event", self._picked)
            self.tabs.setTabToolTip(0, "Click a point to open its strategy in the main window")
        self.table = self._table_widget()
        self.tabs.addTab(self.table, "Table")

    def _table_widget(self) -> QTableWidget:
        frame = self.study.table
        columns = [c for c in ("index", *self.study.keys, *TABLE_COLUMNS[1:4],
                               *dict.fromkeys(c for c, _ in self.study.criteria), *TABLE_COLUMNS[4:]) if c in frame]
        columns = list(dict.fromkeys(columns))
        widget = QTableWidget(len(frame), len(columns), self)
        widget.setObjectName("study_table")
        widget.setHorizontalHeaderLabels(columns)
        for i, (_, row) in enumerate(frame.iterrows()):
            for j, column in enumerate(columns):
                value = row[column]
                text = f"{value:.6g}" if isinstance(value, float) else str(value)
                widget.setItem(i, j, QTableWidgetItem(text))
        widget.cellDoubleClicked.connect(lambda i, _j: self.open_index(int(frame.iloc[i]["index"])))
        return widget

    def _picked(self, event):
        if not len(event.ind):
            return
        self.open_index(int(self.certified.iloc[int(event.ind[0])]["index"]))

    def open_index(self, index: int):
        """Open point `index` in the main window (a failed point has no strategy to show)."""
        path = self.study.result_path(index)
        if path.is_file():
            self.open_point(path)
