"""Colours that stay readable on a light and on a dark palette (WCAG contrast >= 4.5)."""
from __future__ import annotations

from PySide6.QtGui import QColor, QPalette
from PySide6.QtWidgets import QApplication

# a marked field keeps dark text on its light background, whatever the palette's text colour
INVALID_FIELD = "background: #fde2e1; color: #1f1f1f"
LIGHT = {"ok": "#1a7f37", "error": "#b42318"}
DARK = {"ok": "#3fb950", "error": "#ff7b72"}


def is_dark(palette: QPalette | None = None) -> bool:
    palette = palette or QApplication.palette()
    return palette.color(QPalette.ColorRole.Window).lightness() < 128


def text_color(kind: str, palette: QPalette | None = None) -> str:
    """'ok' or 'error' text on the window background of `palette`."""
    return (DARK if is_dark(palette) else LIGHT)[kind]


def luminance(color: QColor) -> float:
    def linear(c: float) -> float:
        return c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4

    return 0.2126 * linear(color.redF()) + 0.7152 * linear(color.greenF()) + 0.0722 * linear(color.blueF())


def contrast(a: QColor, b: QColor) -> float:
    high, low = sorted((luminance(a), luminance(b)), reverse=True)
    return (high + 0.05) / (low + 0.05)
