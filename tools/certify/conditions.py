"""The vocabulary of a certificate: conditions with a residual, a tolerance and a verdict."""
from __future__ import annotations

import math
import sys


class CertificateError(ValueError):
    """A result the check cannot work with: broken, not wrong (exit 2)."""


def condition(name, description, residual, tolerance, unit="", info=False, **extra) -> dict:
    residual = float(residual)
    verdict = "info" if info else ("holds" if residual <= tolerance else "fails")
    if not math.isfinite(residual):  # JSON has no inf or NaN: the certificate must still be written
        residual, description = sys.float_info.max, f"{description} (the residual is not finite)"
    return {"name": name, "description": description, "residual": residual, "tolerance": float(tolerance),
            "unit": unit, "verdict": verdict, **extra}


def verdict(conditions: list[dict]) -> str:
    return "fails" if any(c["verdict"] == "fails" for c in conditions) else "holds"
