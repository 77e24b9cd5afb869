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
    """A certificate made in this process (certify_result, or not_rechecked), with the digest of
    the result it is of: the JSON of a file reads plain dicts, never this, and a copy of the
    result edited since (copy.deepcopy and pickle keep the mark) no longer matches its digest."""

    def __init__(self, certificate: dict, of: dict):
        super().__init__(certificate)
        self.digest = digest(of)


def digest(data: dict) -> str:
    """SHA-256 of a result's numbers and records, its certificate left out, as pickled (under
    1 ms for J1's 3,001 samples, where JSON took 15-30 ms): equal data give equal bytes, and
    anything else (an edit, arrays for lists) only costs a recomputed certificate."""
    import hashlib
    import pickle

    document = {k: v for k, v in data.items() if k != "certificate"}
    return hashlib.sha256(pickle.dumps(document, protocol=pickle.HIGHEST_PROTOCOL)).hexdigest()


def checked(data: dict, fmu_dir: Path | None = None, source: str = "result") -> dict:
    """`data` as it may be shown: itself if its certificate was made in this process or it has
    none (shown as not checked), else a copy with the certificate computed again now against
    the project's FMUs in `fmu_dir` (built first if the sources changed, as check does)."""
    stored = data.get("certificate")
    if stored is None or isinstance(stored, Fresh) and stored.digest == digest(data):
        return data
    from fatigue_opt.api import ensure_fmus
    from fatigue_opt.build.errors import ModelError
    from fatigue_opt.certify import certify_result
    from fatigue_opt.results import check_result

    try:
        check_result(data, source)
        certificate = certify_result(data, ensure_fmus(fmu_dir), source)
    except (ValueError, ModelError, OSError) as exc:  # a broken file (as check's exit 2), or no FMUs to check with
        certificate = not_rechecked(stored, str(exc), data)
    return {**data, "certificate": certificate}


def not_rechecked(stored, reason: str, of: dict) -> Fresh:
    """What is shown instead of a stored certificate that could not be computed again."""
    return Fresh({"verdict": UNCHECKED, "reason": reason, "conditions": [],
                  "stored_verdict": stored.get("verdict") if isinstance(stored, dict) else None}, of)
