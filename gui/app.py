"""fatigue-opt gui [PROBLEM.toml] [--run] [--screenshot FILE.png] [--result FILE.json] [--session DIR]"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from pathlib import Path

WINDOWED = ("xcb", "wayland")  # the platforms that need a display server
SCREENSHOT_SIZE = (1280, 800)


def display_problem(environ=os.environ) -> str | None:
    """Why Qt could not open a window here (it would abort with a core dump), or None.

    Decided before any QApplication exists: QT_QPA_PLATFORM as Qt reads it (empty: xcb, or
    wayland when WAYLAND_DISPLAY is set), then whether that display can be reached and the
    xcb platform plugin's libraries load."""
    platform = environ.get("QT_QPA_PLATFORM", "").split(":")[0].split(";")[0]
    if platform and not platform.startswith(WINDOWED):
        return None  # offscreen, minimal, vnc, eglfs...: no display server needed
    if platform.startswith("wayland") or (not platform and environ.get("WAYLAND_DISPLAY")):
        if environ.get("WAYLAND_DISPLAY"):
            return None
        return "QT_QPA_PLATFORM is wayland but WAYLAND_DISPLAY is not set"
    display = environ.get("DISPLAY")
    if not display:
        return "no display: DISPLAY is not set"
    missing = _xcb_plugin_missing()
    if missing:
        return f"Qt's xcb platform plugin cannot load ({missing}); install the Debian packages of `make system-deps`"
    if not _x_display_opens(display):
        return f"cannot open the X display {display!r}"
    return None


def _xcb_plugin_missing() -> str | None:
    """The error of loading Qt's xcb integration library (it names the missing library), or None."""
    from PySide6 import __file__ as pyside

    library = Path(pyside).parent / "Qt" / "lib" / "libQt6XcbQpa.so.6"
    if not library.is_file():
        return None  # a PySide6 without its own Qt: let Qt decide
    try:
        ctypes.CDLL(str(library))
    except OSError as exc:
        return str(exc)  # e.g. "libxcb-icccm.so.4: cannot open shared object file: ..."
    return None


def _x_display_opens(display: str) -> bool:
    name = ctypes.util.find_library("xcb")
    if name is None:
        return False
    xcb = ctypes.CDLL(name)
    xcb.xcb_connect.restype = ctypes.c_void_p
    xcb.xcb_connect.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
    xcb.xcb_connection_has_error.argtypes = [ctypes.c_void_p]
    xcb.xcb_disconnect.argtypes = [ctypes.c_void_p]
    connection = xcb.xcb_connect(display.encode(), None)
    try:
        return xcb.xcb_connection_has_error(connection) == 0
    finally:
        xcb.xcb_disconnect(connection)


def main(args) -> int:
    if args.screenshot:  # a screenshot needs no display: offscreen unless a platform is asked for
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtWidgets import QApplication

    if QApplication.instance() is None:
        problem = display_problem()
        if problem:
            print(f"error: {problem}. Set DISPLAY (or WAYLAND_DISPLAY) to a running display, or use "
                  f"--screenshot FILE.png, which runs offscreen.", file=sys.stderr)
            return 2
    from PySide6.QtCore import QTimer

    from fatigue_opt.gui.main_window import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("fatigue-opt")
    app.setOrganizationName("fatigue-opt")
    window = MainWindow(getattr(args, "fmu_dir", None))
    if args.problem is not None and not window.open_problem(args.problem):
        print(f"error: {window.status.text()}", file=sys.stderr)
        if args.screenshot:
            return 2
    else:
        from fatigue_opt import paths

        default = paths.PROBLEMS / "j1.toml"  # also in an installed package
        if args.problem is None and default.is_file():
            window.open_problem(default)
    if getattr(args, "result", None):
        window.open_result(args.result)
    shown = window  # what --screenshot grabs: the session's own window when one is opened
    if getattr(args, "session", None):
        shown = window.open_session(args.session)
        if shown is None:
            print(f"error: {window.last_error.text()}", file=sys.stderr)
            return 2
    if args.screenshot:
        window.resize(*SCREENSHOT_SIZE)
        shown.resize(*SCREENSHOT_SIZE)
    window.show()
    outcome = {"code": 0}

    def screenshot():
        shown.grab().save(str(args.screenshot))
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
