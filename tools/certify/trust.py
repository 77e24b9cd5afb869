"""Which certificate a report, the API or the desktop tool may show for a result.

A certificate stored in a file is only a claim: anyone can edit the numbers beside it and keep
its "holds", and a certificate that passes a wrong result is worse than none. So a result read
from a file has its certificate computed again, as `fatigue-opt check` does; one that
certify_result made in this process (a solve here) is shown as it is, so that `solve --report`
does not certify twice. Where the check cannot run, the result gets a certificate that says
so, with the verdict UNCHECKED: never shown as holding.
"""
from __future__ import annotations

from pathlib import Path

UNCHECKED = "unchecked"


class Fresh(dict):
    """A certificate made in this process (certify_result, or not_rechecked); the JSON of a
    file reads plain dicts, never this."""


def checked(data: dict, fmu_dir: Path | None = None, source: str = "result") -> dict:
    """`data` as it may be shown: itself if its certificate was made in this process or it has
    none (shown as not checked), else a copy with the certificate computed again now against
    the project's FMUs in `fmu_dir` (built first if the sources changed, as check does)."""
    stored = data.get("certificate")
    if stored is None or isinstance(stored, Fresh):
        return data
    from fatigue_opt.api import ensure_fmus
    from fatigue_opt.build.errors import ModelError
    from fatigue_opt.certify import certify_result
    from fatigue_opt.results import check_result

    try:
        check_result(data, source)
        certificate = certify_result(data, ensure_fmus(fmu_dir), source)
    except (ValueError, ModelError, OSError) as exc:  # a broken file (as check's exit 2), or no FMUs to check with
        certificate = not_rechecked(stored, str(exc))
    return {**data, "certificate": certificate}


def not_rechecked(stored, reason: str) -> Fresh:
    """What is shown instead of a stored certificate that could not be computed again."""
    return Fresh(verdict=UNCHECKED, reason=reason, conditions=[],
                 stored_verdict=stored.get("verdict") if isinstance(stored, dict) else None)
