"""What scripts call: build the FMUs, solve a problem, write its result."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from . import paths
from .effort import solve_effort
from .problems import EffortProblem, Problem
from .progress import Monitor
from .pulses import solve_pulses
from .results import solution_to_dict, write_result
from .solution import Solution


def ensure_fmus(directory: Path | None = None, progress: Callable[[str], None] = lambda s: None) -> Path:
    """Build the FMUs from the Modelica sources unless they are up to date."""
    from fmu_build.build import build_package

    directory = Path(directory or paths.fmu_dir())
    build_package(paths.MODELICA, directory, progress=progress)
    return directory


def solve(problem: Problem, fmu_dir: Path | None = None, monitor: Monitor | None = None,
          strategy=None) -> Solution:
    """Optimize; or, given `strategy` (effort per interval, or (times, amplitudes)), evaluate it."""
    fmu = paths.fmu_path(problem.model, fmu_dir)
    if isinstance(problem, EffortProblem):
        return solve_effort(problem, fmu, monitor, control=strategy)
    return solve_pulses(problem, fmu, monitor, train=strategy)


def solve_to(problem: Problem, out_dir: Path, fmu_dir: Path | None = None, monitor: Monitor | None = None,
             certify: bool = True, command: str | None = None, strategy=None) -> tuple[Solution, dict, Path]:
    """Solve (or evaluate `strategy`), certify with the adjoint module, write DIR/result.json
    and DIR/trajectory.csv."""
    solution = solve(problem, fmu_dir, monitor, strategy)
    data = solution_to_dict(solution, command)
    if certify:
        from .adjoint import certify_result
        data["certificate"] = certify_result(data)
    path = write_result(data, Path(out_dir))
    return solution, data, path
