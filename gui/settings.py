"""What the desktop tool remembers between sessions (QSettings, an INI file in the user's
configuration directory): recent files, the last directory, the window's geometry and layout."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSettings

ORGANIZATION, APPLICATION = "fatigue-opt", "desktop"
RECENT_COUNT = 8


def store() -> QSettings:
    # INI in the user scope: QSettings.setPath(IniFormat, UserScope, dir) moves it (tests do)
    return QSettings(QSettings.Format.IniFormat, QSettings.Scope.UserScope, ORGANIZATION, APPLICATION)


def recent_files() -> list[Path]:
    value = store().value("recent", [])
    names = [value] if isinstance(value, str) else list(value or [])
    return [Path(name) for name in names]


def remember_file(path: Path):
    """Put `path` first in the recent files and make its directory the last directory."""
    path = Path(path).resolve()
    names = [str(path)] + [str(p) for p in recent_files() if p != path]
    settings = store()
    settings.setValue("recent", names[:RECENT_COUNT])
    settings.setValue("last_directory", str(path.parent))


def forget_file(path: Path):
    store().setValue("recent", [str(p) for p in recent_files() if p != Path(path)])


def last_directory(fallback: Path) -> Path:
    value = store().value("last_directory", "")
    return Path(value) if value and Path(value).is_dir() else fallback


def remember_directory(directory: Path):
    store().setValue("last_directory", str(Path(directory).resolve()))
