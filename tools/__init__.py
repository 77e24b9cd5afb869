"""fatigue-opt: optimal strategies of muscle force under fatigue.

The names of fatigue_opt.api are available here (`import fatigue_opt as fo; fo.run(...)`);
they are imported on first use, so that `import fatigue_opt` stays cheap (and so are
documented in fatigue_opt.api). Subpackages:
fatigue_opt.build (Modelica -> FMU), .solvers, .certify, .report, .studies, .gui.
"""
from __future__ import annotations

_API = frozenset({
    "EffortProblem", "PulseProblem", "SolverOptions", "ProblemError", "load_problem", "save_problem",
    "seed_problem", "seed_names", "validated", "changed",
    "run", "evaluate", "baseline", "Monitor", "ensure_fmus", "solve", "solve_to", "solve_and_certify",
    "baseline_strategy", "baseline_result", "end_start_processes",
    "Result", "ResultError", "read_result",
})



def __getattr__(name: str):
    if name in _API:
        from fatigue_opt import api

        return getattr(api, name)
    raise AttributeError(f"module 'fatigue_opt' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_API})
