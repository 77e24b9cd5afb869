"""Result files: DIR/result.json (everything about a solve) and DIR/trajectory.csv.

A result directory is written as a whole or not at all (write_files), and the places a
command will write to are checked before it does any work (check_directory, check_file).
Non-finite numbers are written as null: JSON has no NaN.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import shutil
import sys
import tempfile
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np

from fatigue_opt.problems import Problem, models, problem_from_dict, problem_to_dict, shown
from fatigue_opt.solution import Solution

FORMAT = "fatigue-opt result"
FORMAT_VERSION = 1
REQUIRED = ("format", "problem", "objective", "final_state", "trajectory", "solver", "status")
# The largest honest result (MAX_INTERVALS = 10,000 intervals, 100,001 samples) has 20 MB and
# checks in 45 s; a file five times larger is refused before it is read.
MAX_RESULT_BYTES = 100_000_000


class ResultError(ValueError):
    """A result file that cannot be used: unreadable, incomplete, or inconsistent."""


class DestinationError(ValueError):
    """A place a command cannot write its output to, found before any work is done."""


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
        if value.dtype.kind == "f" and np.isfinite(value).all():
            return value.tolist()  # Python floats already (a trajectory: 30,000 numbers)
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


PARTIAL = ".partial"


def write_atomic(path: Path, text: str):
    """Write one file as a whole or not at all (see write_files)."""
    path = Path(path)
    write_files(path.parent, {path.name: text})


def write_files(directory: Path, files: dict[str, str]):
    """Write a set of files (name -> text) into `directory` as a whole or not at all.

    A new directory is written complete under a temporary name beside it, then renamed. In an
    existing one, each file is first written in full (and flushed to the disk) to NAME.partial;
    only when all of them are there are they renamed into place, in the given order. So a full
    disk or any other failure leaves the earlier files as they were, and no partial file;
    partial files a killed run left behind are removed first."""
    directory = Path(directory)
    if not directory.is_dir():
        directory.parent.mkdir(parents=True, exist_ok=True)
        staging = directory.with_name(f".{directory.name}{PARTIAL}")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir()
        try:
            for name, text in files.items():
                _write_flushed(staging / name, text, directory / name)
            staging.rename(directory)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return
    partials = {name: directory / (name + PARTIAL) for name in files}
    try:
        for name, text in files.items():
            _write_flushed(partials[name], text, directory / name)
        for name, partial in partials.items():
            partial.replace(directory / name)
    finally:
        for partial in partials.values():
            partial.unlink(missing_ok=True)


def _write_flushed(path: Path, text: str, target: Path):
    try:
        with open(path, "w", encoding="utf-8") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
    except OSError as exc:  # name the file the user asked for, not its temporary name
        raise OSError(exc.errno, exc.strerror, str(target)) from None


def check_directory(path: Path, label: str):
    """DestinationError unless files can be written into the directory `path` (made if need be);
    `label` names the place in the message (e.g. "--out out/j1")."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise DestinationError(f"{label}: is a file, expected a directory")
    _check_can_create(path, label)


def check_file(path: Path, label: str):
    """DestinationError unless the file `path` can be written, or replaced."""
    path = Path(path)
    if path.is_dir():
        raise DestinationError(f"{label}: is a directory, expected a file name")
    if path.exists() and (not path.stat().st_mode & 0o222 or not os.access(path, os.W_OK)):
        raise DestinationError(f"{label}: the file is read-only")
    _check_can_create(path.parent, label)


def _check_can_create(directory: Path, label: str):
    """Create a file in `directory`, or in its nearest existing ancestor (where the writers will
    create it): permissions alone do not tell, e.g. for root or in /proc."""
    absolute = directory.absolute()
    existing = next(p for p in [absolute, *absolute.parents] if p.exists())
    if not existing.is_dir():
        raise DestinationError(f"{label}: {existing} is a file, not a directory")
    try:
        handle, probe = tempfile.mkstemp(dir=existing, prefix=".fatigue-opt-probe-")
    except OSError as exc:
        raise DestinationError(f"{label}: cannot create files in {existing} ({exc.strerror})") from None
    os.close(handle)
    os.unlink(probe)


def write_result(data: dict, directory: Path) -> Path:
    """DIR/result.json and DIR/trajectory.csv, as a whole or not at all."""
    directory = Path(directory)
    write_files(directory, {"trajectory.csv": trajectory_csv(data),
                            "result.json": json.dumps(data, indent=1, allow_nan=False)})
    return directory / "result.json"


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
    data = read_json(path)
    check_result(data, str(path))
    return data


def read_json(path: str | Path):
    """A result or session file's JSON, strictly (no key twice, no NaN); ResultError if not."""
    path = Path(path)
    try:
        if path.exists() and not path.is_file():
            raise ResultError(f"{path}: expected a result file, got a directory or device")
        if path.is_file() and path.stat().st_size > MAX_RESULT_BYTES:
            raise ResultError(f"{path}: expected a result file of at most {MAX_RESULT_BYTES} bytes, got "
                              f"{path.stat().st_size}")
        data = json.loads(path.read_text(encoding="utf-8"), object_pairs_hook=_unique_keys(path),
                          parse_constant=_no_constant(path))
    except OSError as exc:
        raise ResultError(f"{path}: cannot read the file: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ResultError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise ResultError(f"{path}: expected a result file, got arrays or objects nested too deeply to read") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        if isinstance(exc, ResultError):
            raise
        raise ResultError(f"{path}: not a readable result: {str(exc)[:200]}") from None
    return data


def _unique_keys(path: Path):
    """Refuse a key given twice in one object: readers disagree on which one counts (Python's
    json takes the last, others the first), so a check of one would not hold for the other."""
    def pairs(items):
        data = {}
        for key, value in items:
            if key in data:
                raise ResultError(f"{path}: key {key[:60]!r} appears twice in one object")
            data[key] = value
        return data
    return pairs


def _no_constant(path: Path):
    """NaN and Infinity are not JSON (the writers put null); Python's json would accept them."""
    def refuse(name):
        raise ResultError(f"{path}: {name} is not a JSON number (non-finite values are written as null)")
    return refuse


def check_result(data, source: str):
    if not isinstance(data, dict):
        raise ResultError(f"{source}: expected a JSON object at the top level")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise ResultError(f"{source}: missing key(s) {', '.join(missing)}; is this a fatigue-opt result file?")
    if data["format"] != FORMAT:
        raise ResultError(f"{source}: format is {data['format']!r}, expected {FORMAT!r}")
    if "version" in data and (data["version"] != FORMAT_VERSION or isinstance(data["version"], bool)):
        raise ResultError(f"{source}: version is {shown(data['version'])}, this fatigue-opt reads version {FORMAT_VERSION}")
    try:
        problem = problem_from_dict(data["problem"], f"{source} [problem]")
    except ValueError as exc:
        raise ResultError(str(exc)) from None
    if problem.model not in models():
        raise ResultError(f"{source}: unknown model {problem.model!r}")
    if data.get("model", problem.model) != problem.model:
        raise ResultError(f"{source}: model is {data['model']!r} but the problem is on {problem.model!r}")
    finite(data["objective"], f"{source}: objective")
    trajectory = data["trajectory"]
    if not isinstance(trajectory, dict) or "time" not in trajectory:
        raise ResultError(f"{source}: trajectory needs a 'time' column")
    length = len(trajectory["time"])
    for name, column in trajectory.items():
        if not isinstance(column, list) or len(column) != length:
            raise ResultError(f"{source}: trajectory column {name!r} has {len(column) if isinstance(column, list) else '?'}"
                              f" samples, 'time' has {length}")
        for k, v in enumerate(column):
            finite(v, f"{source}: trajectory {name}[{k}]")
    times = trajectory["time"]
    if length < 2 or any(b < a for a, b in zip(times, times[1:])):
        raise ResultError(f"{source}: trajectory time must increase over at least two samples")
    if abs(times[0]) > 1e-12 or abs(times[-1] - problem.t_final) > 1e-9 * max(1.0, problem.t_final):
        raise ResultError(f"{source}: trajectory runs from {times[0]} to {times[-1]} s, the problem from 0 to "
                          f"{problem.t_final} s")
    units = data.get("units", {})
    if not isinstance(units, dict) or not all(isinstance(u, str) for u in units.values()):
        raise ResultError(f"{source}: units: expected an object of variable name -> unit text (\"F\": \"N\"), got "
                          f"{shown(units)}")
    if not isinstance(data["final_state"], dict):
        raise ResultError(f"{source}: final_state: expected an object of state values, got "
                          f"{type(data['final_state']).__name__}")
    for name, value in data["final_state"].items():
        finite(value, f"{source}: final_state {name}")
    if not isinstance(data["solver"], dict):
        raise ResultError(f"{source}: solver: expected an object, got {type(data['solver']).__name__}")
    from fatigue_opt.kinds import kind_named

    kind_named(problem.kind).check_result(data, problem, source)


def finite(value, where: str):
    """ResultError unless `value` is a finite number (no bool, no huge integer)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not _fits_float(value):
        raise ResultError(f"{where}: expected a finite number, got {shown(value)}")


def is_finite(value) -> bool:
    """A finite number, no bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and _fits_float(value)


def _fits_float(value) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer too large for a float
        return False


def result_problem(data: dict) -> Problem:
    return problem_from_dict(data["problem"], "result problem")
