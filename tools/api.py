"""The Python API of fatigue-opt: what scripts and notebooks call (the command line is a thin
layer over the same functions).

    import fatigue_opt as fo

    problem = fo.seed_problem("j1")                      # or fo.load_problem("my.toml")
    for w in (0.5, 1.0, 2.0):
        result = fo.run(fo.changed(problem, weights={"B2": w}))
        print(w, result.objective, result.verdict)
        result.to_dataframe()["MA"].plot(label=f"wB = {w}")

Problems are the frozen dataclasses `EffortProblem` (ThreeCompartment: brain effort B(t) in 1/s,
piecewise constant) and `PulseProblem` (DingForceFatigue: a train of pulses, times in s and
amplitudes in [0, 1]). `load_problem` reads a TOML file; `validated` and `changed` put a problem
built or changed in Python through the same checks as a file, with the same messages
(`ProblemError`, naming the key as the file would spell it, e.g. "[control] upper").

`run` solves (or, given a strategy, evaluates), certifies and returns a `Result`: numpy arrays
with units, a pandas DataFrame, result.json and PDF writers. Progress and cancellation go
through a callback (`progress`) or a `Monitor`.

Units are SI throughout: time in s, effort B in 1/s, motor units MA, MF, Muc in percent of the
pool, force F in N; `Result.units` has the unit of every trajectory column.
"""
from __future__ import annotations

import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Callable

import numpy as np

from fatigue_opt import paths
from fatigue_opt.kinds import kind_named
from fatigue_opt.problems import (EFFORT_MODEL, EffortProblem, Problem, ProblemError, PulseProblem, SolverOptions,
                                  load_problem, problem_from_dict, problem_to_dict, save_problem)
from fatigue_opt.progress import Monitor
from fatigue_opt.results import ResultError, solution_to_dict, write_result
from fatigue_opt.solution import Solution

__all__ = [
    # problems
    "EffortProblem", "PulseProblem", "SolverOptions", "ProblemError", "load_problem", "save_problem",
    "seed_problem", "seed_names", "validated", "changed",
    # solving
    "run", "evaluate", "baseline", "Monitor", "ensure_fmus", "solve", "solve_to", "solve_and_certify",
    "baseline_strategy", "baseline_result", "end_start_processes",
    # results
    "Result", "ResultError", "read_result",
]

Progress = Callable[[int, float], "bool | None"]


# ----------------------------------------------------------------------------------------
# problems


def seed_names() -> list[str]:
    """The names of the problem files that ship with fatigue-opt ("j1", "bakir_times", ...)."""
    return sorted(path.stem for path in paths.PROBLEMS.glob("*.toml"))


def seed_problem(name: str) -> Problem:
    """A shipped problem by file name without .toml, e.g. "j1" (the thesis' J1 on ThreeCompartment,
    T = 30 s, 300 intervals) or "bakir_times" (8 pulse times on DingForceFatigue, T = 0.4 s)."""
    path = paths.PROBLEMS / f"{name}.toml"
    if not path.is_file():
        raise ProblemError(name, "", f"no such seed problem; expected one of {', '.join(seed_names())}")
    return load_problem(path)


def _python(value):
    """numpy scalars and arrays -> Python numbers and lists, as a TOML file would give them."""
    if isinstance(value, dict):
        return {k: _python(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_python(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def validated(problem: Problem, source: str | None = None) -> Problem:
    """`problem` checked exactly as a problem file is (through problems.problem_from_dict): the
    returned problem is equal to what loading its TOML document would give; ProblemError names
    `source` (default problem.source) and the key as the file spells it."""
    if not isinstance(problem, (EffortProblem, PulseProblem)):
        raise TypeError(f"expected an EffortProblem or a PulseProblem, got {type(problem).__name__}")
    source = problem.source if source is None else source
    try:
        document = _python(problem_to_dict(problem))
    except (TypeError, ValueError, AttributeError) as exc:  # e.g. weights that are no dict
        raise ProblemError(source, "", f"cannot be written as a problem file: {exc}") from None
    return problem_from_dict(document, source, default_name=problem.name)


_MERGED = ("weights", "exponents", "parameters")


def changed(problem: Problem, **changes) -> Problem:
    """A copy of `problem` with `changes`, validated (see `validated`).

    Like dataclasses.replace, except that `weights`, `exponents` and `parameters` are merged into
    the present ones (`weights={"B2": 2.0}` changes only wB; a parameter set to None goes back to
    the model's default), and `solver` may be a dict of SolverOptions fields to change
    (`solver={"starts": 2}`). Units are those of the fields: t_final, min_interval, times in s;
    lower, upper, fixed, initial in 1/s."""
    names = {f.name for f in fields(problem)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise ProblemError(problem.source, unknown[0], f"not a field of {type(problem).__name__} "
                                                       f"(fields: {', '.join(sorted(names - {'source', 'model'}))})")
    for name in _MERGED:
        if name in changes and isinstance(changes[name], dict):
            merged = {**getattr(problem, name), **changes[name]}
            changes[name] = {k: v for k, v in merged.items() if v is not None}
    if isinstance(changes.get("solver"), dict):
        allowed = sorted(f.name for f in fields(SolverOptions))
        for key in changes["solver"]:
            if key not in allowed:
                raise ProblemError(problem.source, f"[solver] {key}", f"unknown key (allowed here: {', '.join(allowed)})")
        changes["solver"] = replace(problem.solver, **changes["solver"])
    return validated(replace(problem, **changes), f"changed problem {problem.name!r}")


# ----------------------------------------------------------------------------------------
# solving


def ensure_fmus(directory: Path | None = None, progress: Callable[[str], None] = lambda s: None) -> Path:
    """Build the FMUs from the Modelica sources into `directory` (default paths.fmu_dir()) unless
    they are up to date; returns the directory. `progress` gets one line per FMU built."""
    from fatigue_opt.build.build import build_package

    directory = Path(directory or paths.fmu_dir())
    build_package(paths.MODELICA, directory, progress=progress)
    return directory


def solve(problem: Problem, fmu_dir: Path | None = None, monitor: Monitor | None = None,
          strategy=None, start=None) -> Solution:
    """Optimize; or, given `strategy` (effort per interval in 1/s, or (times in s, amplitudes)),
    evaluate it. `start`: the effort per interval in 1/s the optimizer begins from (effort
    problems; a warm start). The FMUs must be built (see ensure_fmus); `run` does that and more."""
    options = {} if start is None else {"start": start}
    return kind_named(problem.kind).solve(problem, paths.fmu_path(problem.model, fmu_dir), monitor, strategy, **options)


def solve_to(problem: Problem, out_dir: Path, fmu_dir: Path | None = None, monitor: Monitor | None = None,
             certify: bool = True, command: str | None = None, strategy=None) -> tuple[Solution, dict, Path]:
    """Solve (or evaluate `strategy`), certify (fatigue_opt.certify), write DIR/result.json
    and DIR/trajectory.csv; (solution, result data, path of result.json)."""
    solution, data = solve_and_certify(problem, fmu_dir, monitor, certify, command, strategy)
    path = write_result(data, Path(out_dir))
    return solution, data, path


def solve_and_certify(problem: Problem, fmu_dir: Path | None = None, monitor: Monitor | None = None,
                      certify: bool = True, command: str | None = None, strategy=None,
                      start=None) -> tuple[Solution, dict]:
    """Solve (or evaluate `strategy`, or optimize from `start`, see solve) and, with `certify`,
    add the certificate of fatigue_opt.certify; (solution, result data as result.json holds it)."""
    solution = solve(problem, fmu_dir, monitor, strategy, start)
    data = solution_to_dict(solution, command)
    if certify:
        from fatigue_opt.certify import certify_result
        data["certificate"] = certify_result(data, fmu_dir)
    return solution, data


def end_start_processes() -> None:
    """End the processes that the pulse multi-start keeps from one solve to the next (one per
    core beyond this process's, forked at its first multi-start; they hold copies of the files
    and sockets open then), and lift the one-thread BLAS limit this process holds with them.
    The next multi-start forks new ones; at exit, multiprocessing ends them."""
    from fatigue_opt.solvers.pulses import end_start_processes as end

    end()


def _monitor(monitor: Monitor | None, progress: Progress | None, log: Callable[[str], None] | None) -> Monitor:
    if monitor is not None:
        if progress is not None or log is not None:
            raise TypeError("give either a monitor or progress/log callbacks, not both")
        return monitor
    holder: list[Monitor] = []

    def on_iteration(iteration: int, objective: float):
        if progress(iteration, objective) is False:
            holder[0].cancel()

    holder.append(Monitor(report=log, on_iteration=on_iteration if progress else None))
    return holder[0]


def _script_command(problem: Problem) -> str:
    script = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python"
    return f"{script}: fatigue_opt.run on problem {problem.name!r}"


def run(problem: Problem, fmu_dir: Path | None = None, *, strategy=None, certify: bool = True,
        out: Path | None = None, progress: Progress | None = None, log: Callable[[str], None] | None = None,
        monitor: Monitor | None = None, command: str | None = None) -> "Result":
    """Solve `problem` (or evaluate `strategy`), certify it, and return the Result.

    - fmu_dir: where the FMUs are (default paths.fmu_dir()); they are built first if the
      Modelica sources changed.
    - strategy: effort problems: B per interval (1/s, problem.intervals values); pulse problems:
      (times in s, amplitudes in [0, 1]), problem.count of each. Given, it is simulated, not optimized.
    - certify: add the certificate (necessary conditions of optimality; about a second).
    - out: also write out/result.json and out/trajectory.csv (checked writable first).
    - progress(iteration, objective): called at every iteration; returning False cancels the
      solve, which then stops at the next iteration with status "cancelled" and its best point.
    - log(text): the progress lines the command line prints (building, iterations).
    - monitor: a Monitor instead of progress/log (e.g. to cancel from another thread).
    - command: how to regenerate the result, as result.json and the report record it.
    """
    if out is not None:
        from fatigue_opt.results import check_directory
        check_directory(Path(out), f"out={out}")
    fmu_dir = ensure_fmus(fmu_dir, progress=log or (lambda s: None))
    _, data = solve_and_certify(problem, fmu_dir, _monitor(monitor, progress, log), certify,
                                command or _script_command(problem), strategy)
    path = write_result(data, Path(out)) if out is not None else None
    return Result(data, path, fmu_dir)


def evaluate(problem: Problem, strategy, fmu_dir: Path | None = None, **options) -> "Result":
    """Simulate a given strategy on `problem` (no optimization) and return its Result, certified
    unless certify=False. `strategy`: B per interval in 1/s (effort problems) or (times in s,
    amplitudes in [0, 1]) (pulse problems). Other options as for `run`."""
    return run(problem, fmu_dir, strategy=strategy, **options)


def baseline_strategy(problem: Problem):
    """What the seeds compare with: a constant effort of 10 1/s (on another effort model, the
    problem's constant starting control), or the initial train of Bakir et al. (evenly spread
    pulses for other trains), all amplitudes 1; (description, strategy)."""
    from fatigue_opt.problems import GAP_TOLERANCE
    from fatigue_opt.studies.published import BAKIR_TRAINS, THESIS_BASELINE_EFFORT

    if problem.kind == "effort" and problem.model != EFFORT_MODEL:  # the problem's own starting guess
        from fatigue_opt.kinds.effort import control_display

        u, shown, scale = control_display(problem.model)
        return (f"constant {u} = {scale * problem.initial:g}{' ' + shown if shown else ''} (the start)",
                np.full(problem.intervals, problem.initial))
    if problem.kind == "effort":
        low = -np.inf if problem.lower is None else problem.lower
        high = np.inf if problem.upper is None else problem.upper
        effort = float(np.clip(THESIS_BASELINE_EFFORT, low, high))
        return f"constant effort B = {effort:g} 1/s", np.full(problem.intervals, effort)
    initial = BAKIR_TRAINS["initial"][0]
    gaps = np.diff(np.append(initial, problem.t_final))
    if problem.count == len(initial) and gaps.min() >= problem.min_interval - GAP_TOLERANCE and initial[-1] < problem.t_final:
        return "initial train of Bakir et al.", (list(initial), [1.0] * problem.count)
    return "evenly spread train", ([problem.t_final * i / problem.count for i in range(problem.count)],
                                   [1.0] * problem.count)


def baseline_result(problem: Problem, fmu_dir: Path | None = None) -> dict:
    """The baseline strategy evaluated on the same problem (so its J compares), as result data."""
    name, strategy = baseline_strategy(problem)
    renamed = replace(problem, name=name, title=f"baseline: {name}")
    return solution_to_dict(solve(renamed, fmu_dir, strategy=strategy))


def baseline(problem: Problem, fmu_dir: Path | None = None) -> "Result":
    """The baseline strategy (see baseline_strategy) evaluated on `problem`, uncertified."""
    return Result(baseline_result(problem, ensure_fmus(fmu_dir)), fmu_dir=fmu_dir)


# ----------------------------------------------------------------------------------------
# results


def read_result(path: str | Path) -> "Result":
    """A result file (result.json, or a directory holding one) read with the strict checks of
    `fatigue-opt check`; ResultError says what is wrong with it."""
    return Result.load(path)


class Result:
    """The outcome of a solve or an evaluation: the result.json document (`data`) with typed
    access. Arrays are numpy float arrays (a non-finite number, stored as null, reads as NaN);
    `units` has the unit of every trajectory column ("s" for time, "1/s" for B, "N" for F)."""

    def __init__(self, data: dict, path: Path | None = None, fmu_dir: Path | None = None):
        """Wrap result data as solution_to_dict or results.load_result give it; `path` is the
        result.json it was read from or written to, `fmu_dir` the FMUs it was solved with."""
        self.data, self.path, self.fmu_dir = data, Path(path) if path else None, fmu_dir
        self._unchecked = None  # what is shown of a stored certificate that could not be recomputed

    @classmethod
    def load(cls, path: str | Path) -> "Result":
        """Read result.json (or DIR/result.json) with results.load_result's checks."""
        from fatigue_opt.results import load_result

        path = Path(path)
        if path.is_dir():
            path = path / "result.json"
        return cls(load_result(path), path)

    def __repr__(self) -> str:
        verdict = f", certificate {self.verdict}" if self.verdict else ""
        return f"<Result {self.name!r}: {self.status}, J = {self.objective:.10g}{verdict}>"

    # -- the problem and the numbers --

    @property
    def problem(self) -> Problem:
        """The problem solved, as the result file records it."""
        return problem_from_dict(self.data["problem"], str(self.path or "result"))

    @property
    def name(self) -> str:
        """The problem's name ([meta] name)."""
        return self.data["problem"]["meta"]["name"]

    @property
    def objective(self) -> float:
        """J, the maximized functional: for effort problems int (wA*MA^pA - wF*MF^pF - wB*B^2) dt
        over [0, T] (MA, MF in percent, B in 1/s, t in s); for pulse problems sum(w * state(T))
        (F(T) in N by default)."""
        return _number(self.data["objective"])

    @property
    def status(self) -> str:
        """converged, evaluated, unbounded, cancelled, max_iterations or failed."""
        return self.data["status"]

    @property
    def message(self) -> str:
        """The solver's message."""
        return self.data.get("message", "")

    @property
    def units(self) -> dict[str, str]:
        """Unit of each trajectory column and state ("" for dimensionless)."""
        return {"time": "s", **self.data.get("units", {})}

    @property
    def time(self) -> np.ndarray:
        """Sample times of the trajectory, s."""
        return self.trajectory["time"]

    @property
    def trajectory(self) -> dict[str, np.ndarray]:
        """Each sampled variable ("time", states, outputs) as an array; units in `units`."""
        return {name: _array(column) for name, column in self.data["trajectory"].items()}

    @property
    def final_state(self) -> dict[str, float]:
        """The model's states at t = T, in the units of `units`."""
        return {name: _number(value) for name, value in self.data["final_state"].items()}

    @property
    def metrics(self) -> dict[str, float] | None:
        """Effort problems: a = int MA dt (percent s), b = int MF dt (percent s), c = int B dt (1),
        their ratios a/b, a/c, a/(b c); None for pulse problems."""
        metrics = self.data.get("metrics")
        return None if metrics is None else {k: _number(v) for k, v in metrics.items() if not isinstance(v, dict)}

    @property
    def history(self) -> np.ndarray:
        """The objective J at each iteration of the optimizer (empty for an evaluation)."""
        return _array(self.data.get("history", []))

    # -- the strategy --

    @property
    def edges(self) -> np.ndarray | None:
        """Effort problems: the interval edges of the piecewise-constant B, s (N + 1 values)."""
        control = self.data.get("control")
        return None if control is None else _array(control["time"])

    @property
    def effort(self) -> np.ndarray | None:
        """Effort problems: B on each interval, 1/s (N values)."""
        control = self.data.get("control")
        return None if control is None else _array(control["value"])

    @property
    def pulse_times(self) -> np.ndarray | None:
        """Pulse problems: the pulse times t_i, s."""
        pulses = self.data.get("pulses")
        return None if pulses is None else _array(pulses["times"])

    @property
    def amplitudes(self) -> np.ndarray | None:
        """Pulse problems: the pulse amplitudes eta_i, in [0, 1]."""
        pulses = self.data.get("pulses")
        return None if pulses is None else _array(pulses["amplitudes"])

    @property
    def strategy(self):
        """The strategy in the form `evaluate` takes: B per interval (1/s), or (times in s, amplitudes)."""
        return self.effort if self.effort is not None else (self.pulse_times, self.amplitudes)

    # -- the certificate --

    @property
    def certificate(self) -> dict | None:
        """The certificate (each necessary condition with residual, tolerance and verdict), if any.
        One read from a file is only a claim: it is computed again first, once, as `fatigue-opt
        check` does (fatigue_opt.certify.trust)."""
        return self._checked().get("certificate")

    @property
    def verdict(self) -> str | None:
        """"holds" if every condition of the certificate holds, "fails" if one does, "unchecked" if
        the certificate of a result file could not be computed again, None if uncertified."""
        return self.certificate["verdict"] if self.certificate else None

    def _checked(self) -> dict:
        """The data as it may be shown; a recomputed certificate replaces the stored claim in
        `data` (as check writes it), one that could not be recomputed only in what is shown, so
        that `write` keeps the file's own (its next reader checks it again)."""
        from fatigue_opt.certify.trust import UNCHECKED, checked

        if self._unchecked is None:
            shown = checked(self.data, self.fmu_dir, str(self.path or self.name))
            if (shown.get("certificate") or {}).get("verdict") != UNCHECKED:
                self.data = shown
                return shown
            self._unchecked = shown
        return self._unchecked

    def certified(self, fmu_dir: Path | None = None) -> "Result":
        """This result with a (new) certificate, computed on the independent symbolic path against
        the project's FMUs in `fmu_dir` (default: those it was solved with); CertificateError if the
        result cannot be checked."""
        from fatigue_opt.certify import certify_result

        fmu_dir = ensure_fmus(fmu_dir or self.fmu_dir)
        data = {k: v for k, v in self.data.items() if k != "certificate"}
        data["certificate"] = certify_result(data, fmu_dir, str(self.path or self.name))
        return Result(data, None, fmu_dir)

    # -- conversions and files --

    def to_dataframe(self, units_in_columns: bool = False):
        """The trajectory as a pandas DataFrame indexed by time (s), one column per variable.

        The units are in `df.attrs["units"]` (column -> unit), or with `units_in_columns` in the
        column names ("MA [1]", "B [1/s]"); df.attrs also holds name, objective and status."""
        import pandas as pd

        columns = {name: values for name, values in self.trajectory.items() if name != "time"}
        units = self.units
        frame = pd.DataFrame(columns, index=pd.Index(self.time, name="time"))
        if units_in_columns:
            frame.columns = [f"{name} [{units[name]}]" if units.get(name) else name for name in frame.columns]
            frame.index.name = "time [s]"
        frame.attrs.update(name=self.name, objective=self.objective, status=self.status,
                           units={name: units.get(name, "") for name in ["time", *columns]})
        return frame

    def write(self, directory: str | Path) -> Path:
        """Write DIRECTORY/result.json and DIRECTORY/trajectory.csv (as a whole or not at all);
        returns the path of result.json."""
        self.path = write_result(self.data, Path(directory))
        return self.path

    def write_report(self, path: str | Path, baseline: "Result | bool" = True,
                     fmu_dir: Path | None = None) -> Path:
        """Write the PDF report of this result to `path`. `baseline`: True compares with the
        baseline strategy (see baseline_strategy), a Result compares with that one, False with none."""
        from fatigue_opt.report.pdf import write_problem_report

        if baseline is True:
            compared = baseline_result(self.problem, ensure_fmus(fmu_dir or self.fmu_dir))
        else:
            compared = baseline.data if baseline else None
        write_problem_report(self._checked(), Path(path), compared, self.data.get("command"))
        return Path(path)


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def _array(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)
