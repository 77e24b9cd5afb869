"""Modelica unit strings -> SI base units, for the UnitDefinitions of modelDescription.xml."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from fatigue_opt.build.errors import ModelError

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# symbol -> (factor, exponents of the base units)
_SYMBOLS: dict[str, tuple[float, dict[str, int]]] = {
    "1": (1.0, {}),
    "%": (0.01, {}),
    "s": (1.0, {"s": 1}),
    "ms": (1e-3, {"s": 1}),
    "min": (60.0, {"s": 1}),
    "h": (3600.0, {"s": 1}),
    "Hz": (1.0, {"s": -1}),
    "m": (1.0, {"m": 1}),
    "kg": (1.0, {"kg": 1}),
    "g": (1e-3, {"kg": 1}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}),
    "kN": (1e3, {"kg": 1, "m": 1, "s": -2}),
    "J": (1.0, {"kg": 1, "m": 2, "s": -2}),
    "W": (1.0, {"kg": 1, "m": 2, "s": -3}),
    "A": (1.0, {"A": 1}),
    "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
    "mA": (1e-3, {"A": 1}),
    "K": (1.0, {"K": 1}),
    "mol": (1.0, {"mol": 1}),
    "cd": (1.0, {"cd": 1}),
    "rad": (1.0, {"rad": 1}),
    "deg": (math.pi / 180, {"rad": 1}),  # a displayUnit of angles given in rad
}
_FACTOR = re.compile(r"^([A-Za-z%]+|1)(-?\d+)?$")


@dataclass
class Unit:
    name: str
    factor: float = 1.0
    exponents: dict[str, int] = field(default_factory=dict)


def parse_unit(text: str, where: str = "") -> Unit:
    """Parse a Modelica unit such as "N/s", "1/(N.s)", "1/s2" or "%.s"."""
    source = text.strip()
    try:
        if "/" in source:
            numerator, denominator = source.split("/", 1)
            denominator = denominator.strip()
            if denominator.startswith("(") and denominator.endswith(")"):
                denominator = denominator[1:-1]
            factor_n, exp_n = _product(numerator)
            factor_d, exp_d = _product(denominator)
            exponents = dict(exp_n)
            for k, v in exp_d.items():
                exponents[k] = exponents.get(k, 0) - v
            factor = factor_n / factor_d
        else:
            factor, exponents = _product(source)
    except ValueError as exc:
        raise ModelError(f"unit '{text}'{where}: {exc}") from None
    return Unit(source, factor, {k: v for k, v in exponents.items() if v})


def _product(text: str) -> tuple[float, dict[str, int]]:
    factor, exponents = 1.0, {}
    for part in text.strip().split("."):
        match = _FACTOR.match(part.strip())
        if not match or match.group(1) not in _SYMBOLS:
            raise ValueError(f"unknown unit symbol '{part}' (known: {', '.join(sorted(_SYMBOLS))})")
        f, e = _SYMBOLS[match.group(1)]
        power = int(match.group(2) or 1)
        factor *= f ** power
        for k, v in e.items():
            exponents[k] = exponents.get(k, 0) + v * power
    return factor, exponents


def derivative_unit(unit: str | None, where: str = "") -> str | None:
    """The unit of the time derivative of a quantity in `unit`: "N/s" -> "N/s2", "%.s" -> "%",
    "s" -> "1", "1" -> "1/s". Written in the quantity's own symbols, which parse_unit reads."""
    if not unit:
        return None
    parse_unit(unit, where)  # an unknown symbol is reported with the variable
    source = unit.strip()
    powers: dict[str, int] = {}
    numerator, _, denominator = source.partition("/")
    denominator = denominator.strip()
    if denominator.startswith("(") and denominator.endswith(")"):
        denominator = denominator[1:-1]
    for text, sign in ((numerator, 1), (denominator, -1)):
        for part in text.strip().split(".") if text.strip() else []:
            match = _FACTOR.match(part.strip())
            if match.group(1) != "1":
                symbol = match.group(1)
                powers[symbol] = powers.get(symbol, 0) + sign * int(match.group(2) or 1)
    powers["s"] = powers.get("s", 0) - 1

    def product(items) -> str:
        return ".".join(s if p == 1 else f"{s}{p}" for s, p in items)

    up = [(s, p) for s, p in powers.items() if p > 0]
    down = [(s, -p) for s, p in powers.items() if p < 0]
    text = product(up) or "1"
    if down:
        text += "/" + (product(down) if len(down) == 1 else f"({product(down)})")
    return text
