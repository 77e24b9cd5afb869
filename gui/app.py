"""fatigue-opt gui [PROBLEM.toml] [--run] [--screenshot FILE.png] [--result FILE.json]"""
from __future__ import annotations

import sys
from pathlib import Path

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication

from .main_window import MainWindow


def main(args) -> int:
    app = QApplication.instance() or QApplication(sys.argv[:1])
    window = MainWindow(getattr(args, "fmu_dir", None))
    if args.problem is not None and not window.open_problem(args.problem):
        print(f"error: {window.status.text()}", file=sys.stderr)
        if args.screenshot:
            return 2
    else:
        default = Path(__file__).resolve().parents[1] / "tools" / "problems" / "j1.toml"
        if args.problem is None and default.is_file():
            window.open_problem(default)
    if getattr(args, "result", None):
        window.open_result(args.result)
    window.show()
    outcome = {"code": 0}

    def screenshot():
        window.grab().save(str(args.screenshot))
        print(f"screenshot saved to {args.screenshot}")
        app.quit()

    if args.screenshot:
        if args.run:
            window.run_finished.connect(lambda _: QTimer.singleShot(300, screenshot))

            def failed(message):
                outcome["code"] = 1
                screenshot()

            window.run_failed.connect(failed)
        else:
            QTimer.singleShot(500, screenshot)
    if args.run:
        QTimer.singleShot(0, window.start_run)
    code = app.exec()
    return outcome["code"] or code
