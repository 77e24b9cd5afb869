"""What runs on a Dask worker: one point, solved and certified like a single solve.

A worker gets the FMU from a worker plugin (sweep.plugin) that carries its bytes and SHA-256: the
scheduler hands a plugin to every worker, those that join later too, and the plugin writes the
FMU once into a cache directory of the worker's machine, so nothing assumes a shared file
system. Not scattered data: the scheduler's memory manager keeps one replica of that, and a
worker dying with it would cancel every point that waits for it. The
Modelica sources (for the certificate's symbolic path) come with the worker's installation of
fatigue-opt; a worker whose sources differ from the client's refuses the point.
"""
from __future__ import annotations

import functools
import hashlib
import os
import socket
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from fatigue_opt import paths

CACHE = Path(os.environ.get("FATIGUE_OPT_WORKER_CACHE", Path(tempfile.gettempdir()) / "fatigue-opt-worker-fmus"))
_READY: dict[str, Path] = {}  # SHA-256 -> FMU directory of this process


@functools.cache  # once per process (4 ms a point otherwise): its Python code is loaded once too
def sources_digest() -> str:
    """SHA-256 over the Modelica sources (names and contents) of this installation."""
    digest = hashlib.sha256()
    for path in sorted(paths.MODELICA.rglob("*.mo")):
        digest.update(str(path.relative_to(paths.MODELICA)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def fmu_directory(model: str, content: bytes | None, sha256: str) -> Path:
    """A directory laid out like build/fmus holding this FMU, written once per machine;
    `content` None: the FMU must be there already (the plugin wrote it)."""
    if sha256 in _READY:
        return _READY[sha256]
    if content is None:
        raise RuntimeError(f"this worker has no FMU {model} with SHA-256 {sha256}: its plugin did not run")
    if hashlib.sha256(content).hexdigest() != sha256:
        raise ValueError(f"the FMU received for {model} does not have the SHA-256 {sha256}")
    directory = CACHE / sha256
    target = paths.fmu_path(model, directory)
    if not (target.is_file() and hashlib.sha256(target.read_bytes()).hexdigest() == sha256):
        paths.replace_bytes(target, content)  # whole: workers of one machine may race here
    _READY[sha256] = directory
    return directory


def worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def resample(parent: dict | None, problem) -> np.ndarray | None:
    """The parent's effort on this problem's intervals (held piecewise constant in time)."""
    if parent is None or not parent.get("control"):
        return None
    edges = np.asarray(parent["control"]["time"], float)
    values = np.asarray(parent["control"]["value"], float)
    mid = 0.5 * (np.asarray(problem.interval_edges()[:-1]) + np.asarray(problem.interval_edges()[1:]))
    return values[np.clip(np.searchsorted(edges, mid, side="right") - 1, 0, len(values) - 1)]


def solve_point(doc: dict, source: str, digest: str, sha256: str, parent: dict | None, command: str) -> dict:
    """Solve and certify one point; never raises: a failure comes back as its error."""
    from fatigue_opt.api import solve_and_certify
    from fatigue_opt.problems import problem_from_dict

    started = time.perf_counter()
    record = {"worker": worker_name(), "warm_start": None, "cold_after_warm": None}
    try:
        if sources_digest() != digest:
            raise RuntimeError("this worker's fatigue-opt has other Modelica sources than the client's; "
                               "install the same version on every machine")
        problem = problem_from_dict(doc, source)
        fmu_dir = fmu_directory(problem.model, None, sha256)
        start = resample(parent, problem) if problem.kind == "effort" else None
        if start is not None:
            record["warm_start"] = parent["name"]
        _, data = solve_and_certify(problem, fmu_dir, command=command, start=start)
        if start is not None and data["certificate"]["verdict"] != "holds":
            # near an optimum L-BFGS-B may stop on a tiny first decrease of J before the
            # gradient is small; the certificate sees it, and a cold start is the remedy
            _, cold = solve_and_certify(problem, fmu_dir, command=command)
            if cold["certificate"]["verdict"] == "holds" or cold["objective"] >= data["objective"]:
                record.update(warm_start=None, cold_after_warm=parent["name"])
                data = cold
        data["solver"]["warm_start"] = record["warm_start"]
        record.update(ok=True, data=data)
    except Exception as exc:  # a failing point is recorded, not fatal
        where = traceback.extract_tb(exc.__traceback__)[-1]
        record.update(ok=False, error=f"{type(exc).__name__}: {exc} ({Path(where.filename).name}:{where.lineno})")
    record["time"] = time.perf_counter() - started
    return record


def control_of(record: dict) -> dict | None:
    """What a child point needs of its parent's record: its name and effort (small to ship)."""
    if not record.get("ok") or "control" not in record["data"]:
        return None
    data = record["data"]
    return {"name": data["problem"]["meta"]["name"], "control": data["control"]}
