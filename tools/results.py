"""Result files: DIR/result.json (everything about a solve) and DIR/trajectory.csv.

Files are written to a temporary name and renamed, so a failed run never leaves half a file.
Non-finite numbers are written as null: JSON has no NaN.
"""
from __future__ import annotations

import csv
import io
import json
import math
import platform
import sys
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np

from .problems import EFFORT_MODEL, MODELS, PULSE_MODEL, Problem, problem_from_dict, problem_to_dict
from .solution import Solution

FORMAT = "fatigue-opt result"
FORMAT_VERSION = 1
REQUIRED = ("format", "problem", "objective", "final_state", "trajectory", "solver", "status")


class ResultError(ValueError):
    """A result file that cannot be used: unreadable, incomplete, or inconsistent."""


def versions() -> dict[str, str]:
    found = {"python": platform.python_version()}
    for package in ("fatigue-opt", "fmpy", "casadi", "pymoca", "numpy", "scipy"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    return found


def _plain(value):
    """numpy -> Python, non-finite -> None, recursively."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def solution_to_dict(solution: Solution, command: str | None = None) -> dict:
    problem = solution.problem
    data = {
        "format": FORMAT, "version": FORMAT_VERSION,
        "created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": command or " ".join(["fatigue-opt", *sys.argv[1:]]),
        "versions": versions(),
        "problem": problem_to_dict(problem),
        "model": problem.model,
        "objective": solution.objective,
        "status": solution.status,
        "message": solution.message,
        "final_state": solution.final_state,
        "trajectory": solution.trajectory,
        "units": solution.units,
        "solver": solution.solver,
        "history": solution.history,
    }
    if solution.control is not None:
        data["control"] = {**solution.control, "unit": "1/s"}
    if solution.pulses is not None:
        data["pulses"] = {**solution.pulses, "unit_times": "s"}
    if solution.metrics is not None:
        data["metrics"] = solution.metrics
    if solution.evidence is not None:
        data["evidence"] = solution.evidence
    if solution.certificate is not None:
        data["certificate"] = solution.certificate
    return _plain(data)


def write_atomic(path: Path, text: str):
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text, encoding="utf-8")
    partial.replace(path)


def write_result(data: dict, directory: Path) -> Path:
    directory = Path(directory)
    path = directory / "result.json"
    write_atomic(path, json.dumps(data, indent=1, allow_nan=False))
    write_atomic(directory / "trajectory.csv", trajectory_csv(data))
    return path


def trajectory_csv(data: dict) -> str:
    trajectory, units = data["trajectory"], data.get("units", {})
    names = list(trajectory)
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow([f"{n} [{units.get(n, '')}]" if units.get(n) else n for n in names])
    for row in zip(*(trajectory[n] for n in names)):
        writer.writerow(["" if v is None else repr(v) for v in row])
    return out.getvalue()


def load_result(path: str | Path) -> dict:
    """Read and check a result file; ResultError says what is wrong with it."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ResultError(f"{path}: cannot read the file: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ResultError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    check_result(data, str(path))
    return data


def check_result(data, source: str):
    if not isinstance(data, dict):
        raise ResultError(f"{source}: expected a JSON object at the top level")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise ResultError(f"{source}: missing key(s) {', '.join(missing)}; is this a fatigue-opt result file?")
    if data["format"] != FORMAT:
        raise ResultError(f"{source}: format is {data['format']!r}, expected {FORMAT!r}")
    try:
        problem = problem_from_dict(data["problem"], f"{source} [problem]")
    except ValueError as exc:
        raise ResultError(str(exc)) from None
    if problem.model not in MODELS:
        raise ResultError(f"{source}: unknown model {problem.model!r}")
    if data.get("model", problem.model) != problem.model:
        raise ResultError(f"{source}: model is {data['model']!r} but the problem is on {problem.model!r}")
    _finite(data["objective"], f"{source}: objective")
    trajectory = data["trajectory"]
    if not isinstance(trajectory, dict) or "time" not in trajectory:
        raise ResultError(f"{source}: trajectory needs a 'time' column")
    length = len(trajectory["time"])
    for name, column in trajectory.items():
        if not isinstance(column, list) or len(column) != length:
            raise ResultError(f"{source}: trajectory column {name!r} has {len(column) if isinstance(column, list) else '?'}"
                              f" samples, 'time' has {length}")
        for k, v in enumerate(column):
            _finite(v, f"{source}: trajectory {name}[{k}]")
    times = trajectory["time"]
    if length < 2 or any(b < a for a, b in zip(times, times[1:])):
        raise ResultError(f"{source}: trajectory time must increase over at least two samples")
    if abs(times[0]) > 1e-12 or abs(times[-1] - problem.t_final) > 1e-9 * max(1.0, problem.t_final):
        raise ResultError(f"{source}: trajectory runs from {times[0]} to {times[-1]} s, the problem from 0 to "
                          f"{problem.t_final} s")
    if not isinstance(data["final_state"], dict):
        raise ResultError(f"{source}: final_state: expected an object of state values, got "
                          f"{type(data['final_state']).__name__}")
    for name, value in data["final_state"].items():
        _finite(value, f"{source}: final_state {name}")
    if not isinstance(data["solver"], dict):
        raise ResultError(f"{source}: solver: expected an object, got {type(data['solver']).__name__}")
    if problem.model == EFFORT_MODEL:
        control = data.get("control")
        if not isinstance(control, dict) or not all(isinstance(control.get(k), list) for k in ("time", "value")):
            raise ResultError(f"{source}: an effort result needs control.time and control.value")
        if len(control["value"]) != problem.intervals or len(control["time"]) != problem.intervals + 1:
            raise ResultError(f"{source}: control has {len(control['value'])} values on {len(control['time'])} "
                              f"edges, the problem has {problem.intervals} intervals")
        for k, v in enumerate(control["value"]):
            _finite(v, f"{source}: control value[{k}]")
        edges = problem.interval_edges()
        for k, v in enumerate(control["time"]):
            _finite(v, f"{source}: control time[{k}]")
            if abs(v - edges[k]) > 1e-9 * max(1.0, problem.t_final):
                raise ResultError(f"{source}: control time[{k}] = {v!r}, the problem's interval edge is {edges[k]!r}")
    if problem.model == PULSE_MODEL:
        pulses = data.get("pulses")
        if not isinstance(pulses, dict) or not all(isinstance(pulses.get(k), list) for k in ("times", "amplitudes")):
            raise ResultError(f"{source}: a pulse result needs pulses.times and pulses.amplitudes")
        if len(pulses["times"]) != problem.count or len(pulses["amplitudes"]) != problem.count:
            raise ResultError(f"{source}: {len(pulses['times'])} pulse times for count = {problem.count}")
        for k, v in enumerate(pulses["times"] + pulses["amplitudes"]):
            _finite(v, f"{source}: pulses value {k}")


def _finite(value, where: str):
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ResultError(f"{where}: expected a finite number, got {value!r}")


def result_problem(data: dict) -> Problem:
    return problem_from_dict(data["problem"], "result problem")
