"""A session directory (fatigue-opt session --out) in the desktop tool: the figures of its report
(fatigue_opt.report.session: force per train against the task, fatigue states across the
session, the pulse raster) in tabs, and the strategies side by side with the fatigue saved."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtWidgets import QLabel, QTableWidget, QTableWidgetItem, QTabWidget, QVBoxLayout, QWidget

from fatigue_opt.certify.session_file import is_session
from fatigue_opt.report import session as figures
from fatigue_opt.results import ResultError, read_json


def read_session(directory: str | Path) -> dict:
    """DIR/session.json (or that file itself); ResultError says why it is not a session."""
    path = Path(directory)
    path = path / "session.json" if path.is_dir() else path
    if not path.is_file():
        raise ResultError(f"{path}: no session file here (fatigue-opt session FILE --out DIR writes DIR/session.json)")
    data = read_json(path)
    if not is_session(data):
        raise ResultError(f"{path}: not a session file (format {str(data.get('format'))[:60]!r} if any)")
    return data


class SessionView(QWidget):
    """One session, in its own window."""

    def __init__(self, directory: str | Path, parent=None):
        from fatigue_opt.gui.main_window import PlotCanvas  # the canvas that follows its size

        super().__init__(parent)
        self.data = data = read_session(directory)
        problem = data["problem"]
        self.setWindowTitle(f"Session {problem['name']} — fatigue-opt")
        self.resize(1000, 720)
        layout = QVBoxLayout(self)
        # stored claims, not re-checked here: a session's check replays every train and certifies
        # every window again (a minute for 6 trains at K = 3), which `fatigue-opt check` does
        stored = data.get("certificate", {}).get("verdict")
        certificate = (f"{stored} as stored, not re-checked here" if stored else "not checked") + \
            " (fatigue-opt check DIR/session.json computes it)"
        verdicts = [t["solver"].get("certificate", {}).get("verdict") for t in data["trains"]]
        per_train = (f"; trains' windows certified when solved (--certify, as stored): {verdicts.count('holds')} "
                     f"hold, {verdicts.count('fails')} fail" if any(verdicts) else "")
        self.header = QLabel(f"{problem.get('title') or problem['name']}: {len(data['trains'])} of "
                             f"{problem['trains']} trains, status {data['status']}; task F ≥ {problem['force']:g} N "
                             f"over {problem['window'][0]:g}–{problem['window'][1]:g} s of each train; "
                             f"certificate of the session file: {certificate}{per_train}")
        self.header.setWordWrap(True)
        layout.addWidget(self.header)
        self.tabs = QTabWidget(self)
        layout.addWidget(self.tabs)
        self.canvases = {}
        views = [("Task per train", figures.draw_task), ("Fatigue", figures.draw_fatigue)]
        if data["trains"]:
            views.append(("Pulses", figures.draw_raster))
        for name, draw in views:
            canvas = PlotCanvas()
            draw(canvas.figure, data)
            canvas.draw()
            self.canvases[name] = canvas
            self.tabs.addTab(canvas, name)
        self.table = self._table(figures.comparison_rows(data), "session_strategies")
        saved = figures.saved_rows(data)
        self.saved = self._table(saved, "session_saved") if len(saved) > 1 else None
        page = QWidget()
        column = QVBoxLayout(page)
        column.addWidget(self.table)
        if self.saved is not None:
            column.addWidget(QLabel("Fatigue saved by the receding horizon"))
            column.addWidget(self.saved)
        self.tabs.addTab(page, "Baselines")

    def _table(self, rows: list[list], name: str) -> QTableWidget:
        widget = QTableWidget(len(rows) - 1, len(rows[0]), self)
        widget.setObjectName(name)
        widget.setHorizontalHeaderLabels([str(h) for h in rows[0]])
        for i, row in enumerate(rows[1:]):
            for j, value in enumerate(row):
                widget.setItem(i, j, QTableWidgetItem(str(value)))
        widget.resizeColumnsToContents()
        return widget
